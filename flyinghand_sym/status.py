"""Status codes of the generated functions, each defined once: the models emit them, the numeric faces
decode them, and ``c_defines`` writes the same numbers as the C header's ``#define``s.

Every public C function returns ``FH_OK`` (0) on success, ``FH_ERR_NONFINITE`` (100) when an input or a
result is not finite, or one of its own family's codes below.
"""

from __future__ import annotations

from enum import IntEnum


class Common(IntEnum):
    """Codes shared by all functions."""

    OK = 0
    ERR_NONFINITE = 100


class IkStatus(IntEnum):
    """fh_delta_ik: the joint angles of an effector position."""

    OK = 0
    UNREACHABLE = 1
    BEYOND_STOP = 2


class KinStatus(IntEnum):
    """fh_delta_fk, fh_delta_jacobian, fh_delta_singularity, fh_delta_base_wrench, fh_delta_forward_dynamics,
    fh_manipulator_control: the delta at given joint angles (ANGLE_DOMAIN from the embedded build's
    polynomial sin/cos only)."""

    OK = 0
    NO_ASSEMBLY = 1
    SINGULAR = 2
    ANGLE_DOMAIN = 3


class GraspStatus(IntEnum):
    """fh_grasp_matrix."""

    OK = 0
    ZERO_NORMAL = 1


class UavStatus(IntEnum):
    """fh_uav_control."""

    OK = 0
    NO_THRUST_DIRECTION = 1
    NO_YAW_DIRECTION = 2
    UNKNOWN_STATE = 3


FAMILIES = {"": Common, "IK_": IkStatus, "KIN_": KinStatus, "GRASP_": GraspStatus, "UAV_": UavStatus}


def c_defines() -> str:
    """The ``#define FH_...`` lines of every status code (the C header's block).

    Returns
    -------
    str
        One ``#define FH_<FAMILY>_<NAME> <value>`` line per non-zero code after ``FH_OK`` and
        ``FH_ERR_NONFINITE``, each family under a comment naming it.
    """
    lines = [f"#define FH_OK {Common.OK:d}\n", f"#define FH_ERR_NONFINITE {Common.ERR_NONFINITE:d}\n"]
    for prefix, family in FAMILIES.items():
        if family is Common:
            continue
        lines.append("/* " + " ".join(family.__doc__.split()) + " */\n")
        lines += [f"#define FH_{prefix}{m.name} {m.value:d}\n" for m in family if m.value]
    return "".join(lines)
