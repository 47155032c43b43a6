"""Logs as MCAP with ROS 2 message schemas (the ``mcap`` and ``mcap-ros2-support`` packages), which Foxglove
and the ROS 2 tools (``ros2 bag``) read.

Topics:

- ``/link/up/<message>`` and ``/link/down/<message>``: every accepted frame of the serial link, the
  ground station's (up) and the board's (down), as ``flyinghand_msgs/msg/<Message>``: its header
  (``session``, ``seq``, ``t_us``) and its fields with their types and counts (their names in lower case, as
  ROS 2 wants them),
  the schema made from ``link.messages.MESSAGES`` (one definition: the C structs, the codec,
  docs/LINK.md and these schemas all come from it);
- ``/link/raw``: every frame's bytes as sent or received, ``flyinghand_msgs/msg/LinkFrame``, with its
  direction and the receiver's verdict (``accepted`` or the reason of ``Reject``);
- ``/uav/odometry`` (``nav_msgs/msg/Odometry``, frame ``F_i``, NED; child ``F_b``): the UAV's pose and
  its velocity in F_i; ``/manipulator/joint_states`` and ``/gripper/joint_states``
  (``sensor_msgs/msg/JointState``): angles, rates, torques; ``/effector/setpoint``
  (``geometry_msgs/msg/PointStamped``, frame ``F_m``): the effector's setpoint; the state a run fed.

Times are the run's clock (s from its start, or from the firmware's power-on for a run in the loop: the
``origin``) as nanoseconds and as ROS 2 ``builtin_interfaces/Time``. The file is written under a temporary
name beside it and renamed when it is complete.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..extras import require
from ..fileio import plain_mode
from .messages import MESSAGES, Reject

ROS2_TYPES = {"f32": "float32", "u8": "uint8", "u16": "uint16", "u32": "uint32"}
SEP = "=" * 80

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
DEPS = {"std_msgs/Header": HEADER, "builtin_interfaces/Time": TIME,
        "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
        "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
        "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
        "geometry_msgs/Twist": "Vector3 linear\nVector3 angular\n",
        "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
        "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
        "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"}


def _with(text: str, deps) -> str:
    return text + "".join(f"{SEP}\nMSG: {d}\n{DEPS[d]}" for d in deps)


def message_type(name: str) -> str:
    """The ROS 2 type of link message ``name``: ``flyinghand_msgs/msg/`` and its name in CamelCase.

    Parameters
    ----------
    name : str
        The message's name (``setpoint``).

    Returns
    -------
    str
        ``flyinghand_msgs/msg/Setpoint``.
    """
    return "flyinghand_msgs/msg/" + "".join(w.capitalize() for w in name.split("_"))


def ros_field(name: str) -> str:
    """A link field's name as ROS 2 allows it (lower case: the gains' ``K`` is ``k``).

    Parameters
    ----------
    name : str
        The field's name in ``link.messages``.

    Returns
    -------
    str
        Its ROS 2 name.
    """
    return name.lower()


def message_schema(m) -> str:
    """The ROS 2 message definition of a link message (``link.messages.Message``): a header, the frame's
    session, sequence number and clock, then each field with its type and count.

    Parameters
    ----------
    m : Message
        The message.

    Returns
    -------
    str
        ros2msg text with its dependencies.
    """
    lines = ["std_msgs/Header header", "uint16 session", "uint16 seq", "uint32 t_us"]
    for f in m.fields:
        t = ROS2_TYPES[f.type]
        n = ros_field(f.name)
        lines.append(f"{t}[{f.count}] {n}" if f.count > 1 else f"{t} {n}")
    return _with("\n".join(lines) + "\n", ("std_msgs/Header", "builtin_interfaces/Time"))


LINK_FRAME = _with("std_msgs/Header header\nstring direction\nstring message\nuint8[] data\nstring verdict\n",
                   ("std_msgs/Header", "builtin_interfaces/Time"))
JOINT_STATE = _with("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
                    "float64[] effort\n", ("std_msgs/Header", "builtin_interfaces/Time"))
POINT_STAMPED = _with("std_msgs/Header header\ngeometry_msgs/Point point\n",
                      ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point"))
ODOMETRY = "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n" \
           "geometry_msgs/TwistWithCovariance twist\n" + "".join(
               f"{SEP}\nMSG: {d}\n{DEPS[d]}" for d in (
                   "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
                   "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                   "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"))


def _stamp(t: float, frame: str = "") -> dict:
    ns = int(round(t * 1e9))
    return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": frame}


class McapLog:
    """An MCAP file of ROS 2 messages being written (see the module's text); a context manager.

    Parameters
    ----------
    path : str or Path
        The file, renamed into place by ``close`` (its folder is made when missing).
    origin : float, default 0.0
        The run's time (s) that is the log's zero: every message's time is t - origin, which MCAP needs
        at or above 0 (the firmware's boot comes before the mission's t = 0).
    """

    def __init__(self, path, origin: float = 0.0):
        self.origin = float(origin)
        writer = require("mcap_ros2.writer", "--mcap").Writer
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".partial", dir=self.path.parent)
        self._fh = os.fdopen(fd, "wb")
        os.fchmod(fd, plain_mode())          # a plain open's permissions, not mkstemp's 0600
        self._w = writer(self._fh)
        self._schemas: dict = {}
        self.counts: dict = {}

    def _schema(self, datatype: str, text: str):
        if datatype not in self._schemas:
            self._schemas[datatype] = self._w.register_msgdef(datatype, text)
        return self._schemas[datatype]

    def _write(self, topic: str, datatype: str, text: str, t: float, msg: dict) -> None:
        ns = int(round((t - self.origin) * 1e9))
        msg["header"] = _stamp(t - self.origin, msg["header"]["frame_id"])
        self._w.write_message(topic, self._schema(datatype, text), msg, log_time=ns, publish_time=ns,
                              sequence=self.counts.get(topic, 0))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def frame(self, t: float, direction: str, data: bytes, frame=None, verdict: int = 0) -> None:
        """One frame of the link: its bytes (``/link/raw``) and, accepted, its message (``/link/<dir>/<name>``).

        Parameters
        ----------
        t : float
            When it was sent or received (s).
        direction : {"up", "down"}
            The ground station's (up) or the board's (down).
        data : bytes
            The frame as on the wire.
        frame : link.codec.Frame, optional
            The accepted frame, decoded (None: rejected, ``verdict`` says why).
        verdict : int, default 0
            0 accepted, else a ``Reject`` value.
        """
        name = frame.message.name if frame is not None else ""
        self._write("/link/raw", "flyinghand_msgs/msg/LinkFrame", LINK_FRAME, t,
                    {"header": _stamp(t, "link"), "direction": direction, "message": name, "data": bytes(data),
                     "verdict": "accepted" if verdict == 0 else Reject(verdict).name})
        if frame is not None:
            msg = {"header": _stamp(t, "link"), "session": frame.session, "seq": frame.seq, "t_us": frame.t_us}
            for f in frame.message.fields:
                v = frame.values[f.name]
                msg[ros_field(f.name)] = list(v) if f.count > 1 else v
            self._write(f"/link/{direction}/{name}", message_type(name), message_schema(frame.message), t, msg)

    def joint_state(self, topic: str, t: float, names, position, velocity, effort) -> None:
        """A ``sensor_msgs/msg/JointState`` (rad or m, rad/s or m/s, N*m)."""
        self._write(topic, "sensor_msgs/msg/JointState", JOINT_STATE, t,
                    {"header": _stamp(t), "name": list(names), "position": [float(x) for x in position],
                     "velocity": [float(x) for x in velocity], "effort": [float(x) for x in effort]})

    def point(self, topic: str, t: float, p, frame: str) -> None:
        """A ``geometry_msgs/msg/PointStamped`` (m) in ``frame``."""
        self._write(topic, "geometry_msgs/msg/PointStamped", POINT_STAMPED, t,
                    {"header": _stamp(t, frame), "point": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}})

    def odometry(self, topic: str, t: float, p, q_wxyz, v, w) -> None:
        """A ``nav_msgs/msg/Odometry``: position (m) and attitude in F_i, velocity in F_i (m/s) and body rate
        in F_b (rad/s)."""
        vec = lambda a: {"x": float(a[0]), "y": float(a[1]), "z": float(a[2])}  # noqa: E731
        self._write(topic, "nav_msgs/msg/Odometry", ODOMETRY, t, {
            "header": _stamp(t, "F_i"), "child_frame_id": "F_b",
            "pose": {"pose": {"position": vec(p), "orientation": {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]),
                                                                  "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}},
                     "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": vec(v), "angular": vec(w)}, "covariance": [0.0] * 36}})

    def close(self) -> Path:
        """Finish the file and rename it into place.

        Returns
        -------
        Path
            The file.
        """
        self._w.finish()
        self._fh.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abandon(self) -> None:
        """Remove the temporary file (nothing at ``path`` is touched)."""
        self._fh.close()
        Path(self._tmp).unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if exc[0] is None:
            self.close()
        else:
            self.abandon()


def log_result(log: McapLog, res, step: int = 1) -> None:
    """The state of a simulated run (``sim.run.Result``) into ``log``: the UAV's odometry, the joints', the
    gripper's and the effector's setpoint, every ``step``-th tick.

    Parameters
    ----------
    log : McapLog
        The file.
    res : Result
        The run.
    step : int, default 1
        Ticks between two messages.
    """
    p, q, v, w = res.x("p_b_i"), res.x("q_b_i"), res.x("v_b_i"), res.x("omega_b")
    th, dth, tau = res.x("theta"), res.x("dtheta"), res.hold("tau_man")
    s, ds, tau_m = res.x("s"), res.x("ds"), res.hold("tau_m")
    ref = res.hold("p_ref_m")
    for k in range(0, res.t.size, step):
        t = float(res.t[k])
        log.odometry("/uav/odometry", t, p[:, k], q[:, k], v[:, k], w[:, k])
        log.joint_state("/manipulator/joint_states", t, ("theta_1", "theta_2", "theta_3"), th[:, k], dth[:, k],
                        tau[:, k])
        log.joint_state("/gripper/joint_states", t, ("s",), s[:, k], ds[:, k], tau_m[:, k])
        log.point("/effector/setpoint", t, ref[:, k], "F_m")


def decoded_frame(data: bytes):
    """A frame's verdict and, accepted, its decoding (``codec.decode``), for logging.

    Parameters
    ----------
    data : bytes
        The frame without its 0x00 delimiter.

    Returns
    -------
    (int, Frame or None)
        0 and the frame, or the ``Reject`` value and None.
    """
    from .codec import LinkError, decode

    try:
        return 0, decode(data)
    except LinkError as e:
        return int(getattr(e, "reason", Reject.FRAMING)), None


__all__ = ["MESSAGES", "McapLog", "decoded_frame", "log_result", "message_schema", "message_type", "ros_field"]
