"""What is exported to C: one entry per public function, with the targets it is built for.

The derivation writer, the C generator, the tests and the simulator all read these same entries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..control.gripper import gripper_control
from ..control.manipulator import manipulator_control, manipulator_impedance, manipulator_kinematics
from ..control.uav import attitude_control, uav_control
from ..models import contact, delta, gripper, quadrotor
from ..params import Params
from ..symbolic import SymbolicFunction

HOST, ARDUINO = "host", "arduino"


@dataclass(frozen=True)
class Entry:
    """One function of the generated libraries: its name, builder, targets and the module it comes from."""
    name: str
    build: Callable[[Params], SymbolicFunction]
    targets: tuple[str, ...]
    module: str  # where the model lives, for the file stamps

    def function(self, params: Params) -> SymbolicFunction:
        sf = self.build(params)
        if sf.name != self.name:
            raise ValueError(f"catalogue entry {self.name} built {sf.name}")
        return sf


CATALOGUE: tuple[Entry, ...] = (
    Entry("fh_delta_ik", lambda p: delta.delta_ik(p.manipulator), (HOST, ARDUINO), "models/delta.py"),
    Entry("fh_delta_fk", lambda p: delta.delta_fk(p.manipulator), (HOST, ARDUINO), "models/delta.py"),
    Entry("fh_delta_jacobian", lambda p: delta.delta_jacobian(p.manipulator), (HOST, ARDUINO), "models/delta.py"),
    Entry("fh_manipulator_control", manipulator_control, (HOST, ARDUINO), "control/manipulator.py"),
    Entry("fh_manipulator_kinematics", manipulator_kinematics, (HOST, ARDUINO), "control/manipulator.py"),
    Entry("fh_manipulator_impedance", manipulator_impedance, (HOST, ARDUINO), "control/manipulator.py"),
    Entry("fh_gripper_control", gripper_control, (HOST, ARDUINO), "control/gripper.py"),
    Entry("fh_delta_singularity", lambda p: delta.delta_singularity(p.manipulator), (HOST,), "models/delta.py"),
    Entry("fh_delta_base_wrench", delta.delta_base_wrench, (HOST,), "models/delta.py"),
    Entry("fh_delta_forward_dynamics", delta.delta_forward_dynamics, (HOST,), "models/delta.py"),
    Entry("fh_quad_mixer", lambda p: quadrotor.quad_mixer(p.quadrotor), (HOST,), "models/quadrotor.py"),
    Entry("fh_quad_allocate", lambda p: quadrotor.quad_allocate(p.quadrotor), (HOST,), "models/quadrotor.py"),
    Entry("fh_quad_dynamics", quadrotor.quad_dynamics, (HOST,), "models/quadrotor.py"),
    Entry("fh_uav_control", uav_control, (HOST,), "control/uav.py"),
    Entry("fh_attitude_control", attitude_control, (HOST,), "control/uav.py"),
    Entry("fh_contact_force", lambda p: contact.contact_force(p.contact), (HOST,), "models/contact.py"),
    Entry("fh_grasp_matrix", lambda p: contact.grasp_matrix(gripper.n_contacts(p.gripper)), (HOST,),
          "models/contact.py"),
    Entry("fh_gripper_dynamics", gripper.gripper_dynamics, (HOST,), "models/gripper.py"),
)


def entries(target: str | None = None) -> tuple[Entry, ...]:
    """The catalogue's entries, in their order.

    Parameters
    ----------
    target : {"host", "arduino"}, optional
        Only those built for it.

    Returns
    -------
    tuple of Entry
        Name, builder, targets and module per function.
    """
    return tuple(e for e in CATALOGUE if target is None or target in e.targets)


def entry(name: str) -> Entry:
    """The catalogue entry of a function.

    Parameters
    ----------
    name : str
        ``fh_...``.

    Returns
    -------
    Entry
        Raises KeyError naming the known functions.
    """
    for e in CATALOGUE:
        if e.name == name:
            return e
    raise KeyError(f"no catalogue entry named {name}; known: {', '.join(e.name for e in CATALOGUE)}")
