"""Frame conventions in one place.

F_i inertial with z down (gravity +g along z of F_i); F_b body at the UAV c.g. (thrust along -z of F_b);
F_m manipulator base; F_e end effector (palm base). ``p_a_b`` is the position of frame a's origin in
frame b; ``R_a_b`` rotates a into b: ``v_b = R_a_b @ v_a``.
"""

from __future__ import annotations

import numpy as np
import sympy as sp


def skew(v) -> sp.Matrix:
    """Skew-symmetric matrix S(v) with S(v) w = v x w.

    Parameters
    ----------
    v : 3-vector
        SymPy matrix or sequence.

    Returns
    -------
    sympy.Matrix
        S(v), 3 x 3.
    """
    v = sp.Matrix(v)
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def cross(a, b) -> sp.Matrix:
    """a x b for 3-vectors (SymPy matrices or sequences).

    Parameters
    ----------
    a, b : 3-vectors
        SymPy matrices or sequences.

    Returns
    -------
    sympy.Matrix
        a x b.
    """
    return sp.Matrix(a).cross(sp.Matrix(b))


def vec(name: str, n: int = 3) -> sp.Matrix:
    """Column of n real symbols name_0 .. name_{n-1}.

    Parameters
    ----------
    name : str
        The symbols' stem.
    n : int, default 3
        How many.

    Returns
    -------
    sympy.Matrix
        n x 1 of real symbols.
    """
    return sp.Matrix(sp.symbols(f"{name}_0:{n}", real=True))


E_Z = sp.Matrix([0, 0, 1])


def rpy_matrix(rpy) -> np.ndarray:
    """Numeric R = Rz(yaw) Ry(pitch) Rx(roll) (rotates the child frame into the parent).

    Parameters
    ----------
    rpy : sequence of 3
        Roll, pitch, yaw (rad).

    Returns
    -------
    numpy.ndarray
        3 x 3 rotation.
    """
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp_, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp_], [0, 1, 0], [-sp_, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def hover_gravity_m(rpy_m_b, g: float) -> np.ndarray:
    """Gravity in F_m at level hover (R_b_i = I): R_m_b^T [0, 0, g] (F_i z down).

    Parameters
    ----------
    rpy_m_b : sequence of 3
        The mount's roll, pitch, yaw (rad).
    g : float
        Gravity (m/s^2).

    Returns
    -------
    numpy.ndarray
        g_m (m/s^2), entries below 1e-12 g set to 0.
    """
    R_m_b = rpy_matrix(rpy_m_b)
    v = R_m_b.T @ np.array([0.0, 0.0, g])
    v[np.abs(v) < 1e-12 * g] = 0.0
    return v


def quat_rotation_rows(q, s=2) -> tuple:
    """The rows of R_b_i of the quaternion q = (w, x, y, z), in any arithmetic (SymPy, CasADi, NumPy).

    Parameters
    ----------
    q : sequence of 4
        Quaternion (w, x, y, z) of F_b in F_i (-).
    s : scalar, default 2
        Scale of the quadratic terms: 2 is exact for |q| = 1; 2 / |q|^2 gives the rotation of q / |q|
        (no square root needed).

    Returns
    -------
    tuple of 3 tuples of 3
        R_b_i row by row (v_i = R v_b).
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ((1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)),
            (s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)),
            (s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)))


def quat_to_rot(q, s=2) -> sp.Matrix:
    """R_b_i of the quaternion q = (w, x, y, z) as a SymPy matrix (see ``quat_rotation_rows``).

    Parameters
    ----------
    q : sequence of 4
        Quaternion (w, x, y, z) (-).
    s : scalar, default 2
        2 for a unit q; 2 / |q|^2 for the rotation of q / |q|.

    Returns
    -------
    sympy.Matrix
        3 x 3 rotation F_b -> F_i.
    """
    return sp.Matrix(quat_rotation_rows(q, s))


def quat_rate(q, w_b) -> sp.Matrix:
    """q' = 1/2 q (x) (0, w_b): quaternion kinematics with the body rate w_b.

    Parameters
    ----------
    q : sequence of 4
        Quaternion (w, x, y, z).
    w_b : sequence of 3
        Body rate (rad/s).

    Returns
    -------
    sympy.Matrix
        q' (1/s), 4 x 1.

    References
    ----------
    Paper (1).
    """
    qw, qx, qy, qz = q
    wx, wy, wz = w_b
    return sp.Rational(1, 2) * sp.Matrix([-qx * wx - qy * wy - qz * wz,
                                          qw * wx + qy * wz - qz * wy,
                                          qw * wy - qx * wz + qz * wx,
                                          qw * wz + qx * wy - qy * wx])


def vee(S) -> sp.Matrix:
    """(S32, S13, S21) of a skew-symmetric matrix.

    Parameters
    ----------
    S : sympy.Matrix
        3 x 3 skew-symmetric.

    Returns
    -------
    sympy.Matrix
        The 3-vector v with S = S(v).
    """
    return sp.Matrix([S[2, 1], S[0, 2], S[1, 0]])
