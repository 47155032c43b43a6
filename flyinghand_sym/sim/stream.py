"""What the ground station sends the board during a mission: the messages of ``link.messages`` made from a
simulated run (the setpoints and the base motion the board would get from the tracker), at the ground
station's rate.
"""

from __future__ import annotations

import numpy as np

from ..control.impedance import loop_gains
from ..params import Params


def ground_station_messages(res, params: Params, rate: float | None = None) -> list[tuple[float, str, dict]]:
    """The mission as the ground station streams it: the gains and ``arm`` at 0 s, then at every period of
    ``rate`` the manipulator's and the gripper's setpoints with the hybrid state (``setpoint``) and the
    UAV's motion at the manipulator's base in F_m (``base_motion``), as the run logged them; ``arm`` with 0
    (disarm) at the end.

    Parameters
    ----------
    res : Result
        A simulated run (``sim.run.simulate``).
    params : Params
        Its parameter set (the gains sent).
    rate : float, optional
        Hz; the UAV position loop's (``quadrotor.control_rate``, the ground station's) by default.

    Returns
    -------
    list of (float, str, dict)
        (time s, message name, field values in their units), in time order.
    """
    rate = params.quadrotor.control_rate if rate is None else rate
    gm, gh = loop_gains(params, "manipulator"), loop_gains(params, "gripper")
    out = [(0.0, "gains", {"K": [gm.stiffness] * 3, "D": [gm.damping] * 3, "K_h": gh.stiffness,
                           "D_h": gh.damping}),
           (0.0, "arm", {"armed": 1})]
    if not res.t.size:
        return out
    p_ref, s_ref = res.hold("p_ref_m"), res.hold("s_ref")[0]
    g_m, a_m, w_m, dw_m = res.out("g_m"), res.out("a_m"), res.out("omega_m"), res.out("domega_m")
    for t in np.arange(0.0, res.t[-1] - 1e-9, 1.0 / rate):   # [0, end): disarm at the end
        k = min(int(np.searchsorted(res.t, t - 1e-12)), res.t.size - 1)
        out.append((float(t), "setpoint", {"p_ref": p_ref[:, k].tolist(), "s_ref": float(s_ref[k]),
                                           "state": int(res.state[k])}))
        out.append((float(t), "base_motion", {"g_m": g_m[:, k].tolist(), "a_m": a_m[:, k].tolist(),
                                              "omega_m": w_m[:, k].tolist(), "domega_m": dw_m[:, k].tolist()}))
    out.append((float(res.t[-1]), "arm", {"armed": 0}))
    return out
