"""Closed-form inverse kinematics of a 6R arm with a spherical wrist (the reference robot's).

Geometry, from the chain at q = 0 (zts_fmu.motion.chain, product of exponentials: world
axes a_i through points o_i, the frame's pose M_f(0)): joint 1 not parallel to joint 2,
joints 2 and 3 parallel, the axes of joints 4, 5 and 6 through one point c0 (the wrist
centre). The pose (p, R) of the frame gives Rg = R R_f(0)^T = Rot(a_1, q_1) ... Rot(a_6, q_6)
and the wrist centre c = p - Rg (p_f(0) - c0), which only joints 1-3 move:

- q1: rotations about axes parallel to a_2 keep the component along a_2, so
  (Rot(a_1, -q1) (c - o1)) . a_2 = (c0 - o1) . a_2: A cos q1 + B sin q1 = C, two roots
  (shoulder front / back);
- q3: in the plane normal to a_2 the arm is a planar two-link arm: the distance of c from
  joint 2 fixes q3 up to its sign (elbow up / down), q2 turns the planar arm onto c;
- q4, q5: Rot(a_4, q4) Rot(a_5, q5) a_6 = W a_6 with W = (Rot(a_1, q1) Rot(a_2, q2)
  Rot(a_3, q3))^T Rg, two roots (Paden-Kahan subproblem 2: wrist flip); q6 by subproblem 1.

Eight candidates; :class:`SphericalWristIk` keeps the one nearest the seed (each angle
moved by whole turns to the one nearest the seed's), so a path solved sample by sample,
each seeded with the last, stays on one branch. A robot file whose wrist axes miss one
point, or whose joints 2 and 3 are not quite parallel, is solved on the ideal geometry and
then by Newton steps on the exact chain (``newton_steps`` says how many the last call
took). Poses out of reach, at a shoulder singularity (the wrist centre on axis 1) or at a
wrist singularity (axes 4 and 6 aligned: only q4 + q6 is fixed) raise KinematicsError
naming the pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import KinematicsError
from zts_fmu.motion.chain import SerialChain, rotation_vectors

__all__ = [
    "SphericalWristIk",
    "WristGeometry",
    "wrist_geometry",
    "EXACT_TOL",
    "NEAR_IDEAL_OFFSET_M",
    "NEAR_IDEAL_ANGLE",
    "SINGULAR_TOL",
]

EXACT_TOL = 1e-12
"""Geometry deviations [m, rad] up to this count as ideal: no Newton step follows."""
NEAR_IDEAL_OFFSET_M = 1e-2
"""Largest miss of the wrist axes from one point [m] still solved in closed form + Newton."""
NEAR_IDEAL_ANGLE = 1e-2
"""Largest angle between the axes of joints 2 and 3 [rad] still solved that way."""
SINGULAR_TOL = 1e-9
"""A lever below this (sine of the angle of axes 4 and 6, or the wrist centre's distance
from axis 1 over the arm's size) is a singularity: the IK raises."""
_REACH_RTOL = 1e-12  # rounding allowed beyond the workspace boundary (|cos| <= 1 + this)
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class WristGeometry:
    """The numbers the closed form needs, from the chain at q = 0 (world frame).

    a : (6, 3) unit joint axes; o : (6, 3) points on them; c0 : (3,) wrist centre;
    frame_position, frame_rotation : the frame at q = 0; s3 : +-1, a_3 = s3 a_2 (ideal);
    wrist_offset_m : largest distance of the wrist axes from c0; parallel_angle : angle of
    a_2 and a_3; exact : both within EXACT_TOL (no Newton step); scale : the arm's size [m]
    """

    a: np.ndarray
    o: np.ndarray
    c0: np.ndarray
    frame_position: np.ndarray
    frame_rotation: np.ndarray
    s3: float
    wrist_offset_m: float
    parallel_angle: float
    exact: bool
    scale: float


def _line_distance(point: np.ndarray, a: np.ndarray, o: np.ndarray) -> float:
    d = point - o
    return float(np.linalg.norm(d - a * (d @ a)))


def wrist_geometry(chain: SerialChain) -> WristGeometry | None:
    """The spherical-wrist geometry of a chain, or None when it has none (numeric IK then).

    None unless: six joints, axis 1 not parallel to axis 2, axes 2 and 3 parallel within
    NEAR_IDEAL_ANGLE, the wrist axes within NEAR_IDEAL_OFFSET_M of one point, axes 4-5 and
    5-6 not parallel, and a planar arm with two links of non-zero length.
    """
    if chain.n != 6:
        return None
    poses = chain.poses(np.zeros((1, 6)))
    a, o = poses.axes[0], poses.origins[0]
    sine = lambda u, v: float(np.linalg.norm(np.cross(u, v)))  # noqa: E731
    if sine(a[0], a[1]) < 0.1 or sine(a[3], a[4]) < 0.1 or sine(a[4], a[5]) < 0.1:
        return None
    angle = math.asin(min(1.0, sine(a[1], a[2])))
    if angle > NEAR_IDEAL_ANGLE:
        return None
    # the point nearest the three wrist axes (least squares)
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for i in (3, 4, 5):
        P = np.eye(3) - np.outer(a[i], a[i])
        A += P
        b += P @ o[i]
    c0 = np.linalg.solve(A, b)
    offset = max(_line_distance(c0, a[i], o[i]) for i in (3, 4, 5))
    if offset > NEAR_IDEAL_OFFSET_M:
        return None
    n = a[1]
    P = np.eye(3) - np.outer(n, n)
    scale = float(np.linalg.norm(c0 - o[1]) + np.linalg.norm(poses.position[0] - c0) + 1.0)
    u, w = P @ (o[2] - o[1]), P @ (c0 - o[2])
    if min(np.linalg.norm(u), np.linalg.norm(w)) < 1e-6 * scale:
        return None
    return WristGeometry(
        a=a.copy(), o=o.copy(), c0=c0, frame_position=poses.position[0].copy(),
        frame_rotation=poses.rotation[0].copy(), s3=1.0 if a[2] @ n > 0 else -1.0,
        wrist_offset_m=offset, parallel_angle=angle,
        exact=offset <= EXACT_TOL * scale and angle <= EXACT_TOL, scale=scale,
    )  # fmt: skip


class _NumpyMath:
    """The closed form's functions on arrays (a path's poses at once)."""

    sqrt, cos, sin, atan2, hypot = np.sqrt, np.cos, np.sin, np.arctan2, np.hypot

    @staticmethod
    def acos(x):  # the workspace boundary: |x| a rounding beyond 1 is the boundary itself
        return np.arccos(np.clip(x, -1.0, 1.0))

    @staticmethod
    def pos(x):
        return np.maximum(x, 0.0)

    @staticmethod
    def div(a, b):
        return a / np.where(b == 0.0, 1e-300, b)


class _FloatMath:
    """The same functions on Python floats (one pose in a 1 kHz loop: no array overhead)."""

    sqrt, cos, sin, atan2, hypot = math.sqrt, math.cos, math.sin, math.atan2, math.hypot

    @staticmethod
    def acos(x):
        return math.acos(min(1.0, max(-1.0, x)))

    @staticmethod
    def pos(x):
        return x if x > 0.0 else 0.0

    @staticmethod
    def div(a, b):
        return a / (b if b != 0.0 else 1e-300)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _rodrigues(a, v, c, s):
    """Rot(a, th) v with c = cos th, s = sin th, componentwise (a constant, v rows)."""
    axv = _cross(a, v)
    av = _dot(a, v) * (1.0 - c)
    return (v[0] * c + axv[0] * s + a[0] * av, v[1] * c + axv[1] * s + a[1] * av,
            v[2] * c + axv[2] * s + a[2] * av)  # fmt: skip


class _Constants:
    """What the closed form reads of the geometry, in the basis (e1, e2, n) of axis 2 (n =
    a_2, e1 x e2 = n): the planar arm's two links and the wrist's axes as components."""

    def __init__(self, geo: WristGeometry) -> None:
        a, o, c0 = geo.a, geo.o, geo.c0
        n = a[1]
        e1 = np.cross(n, a[0])
        if np.linalg.norm(e1) < 1e-6:  # pragma: no cover - excluded by wrist_geometry
            raise KinematicsError("axes 1 and 2 are parallel")
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        B = np.array([e1, e2, n])
        self.basis = B
        a1 = a[0]
        # dot products of the pose's vectors with these, in one product: v @ M
        self.M = np.array([a1, e1, e2, n, np.cross(a1, e1), np.cross(a1, e2), np.cross(a1, n)]).T
        self.a1e = (float(a1 @ e1), float(a1 @ e2), float(a1 @ n))
        self.o12 = (float((o[0] - o[1]) @ e1), float((o[0] - o[1]) @ e2))
        self.c0n = float((c0 - o[0]) @ n)
        u, w = B @ (o[2] - o[1]), B @ (c0 - o[2])
        self.u, self.w = (float(u[0]), float(u[1])), (float(w[0]), float(w[1]))
        self.uu, self.ww = float(u[:2] @ u[:2]), float(w[:2] @ w[:2])
        A3 = float(u[0] * w[0] + u[1] * w[1])
        B3 = float(u[1] * w[0] - u[0] * w[1])  # u . Rot(n, psi) w = A3 cos + B3 sin
        self.rho3, self.phi3 = math.hypot(A3, B3), math.atan2(B3, A3)
        self.s3 = geo.s3
        a4, a5, a6 = a[3], a[4], a[5]
        k = np.cross(a4, a5)
        ref6 = np.cross(a6, a5)
        ref6 /= np.linalg.norm(ref6)
        self.A4, self.A5, self.K = (tuple(float(x) for x in B @ v) for v in (a4, a5, k))
        self.cos45 = float(a4 @ a5)
        self.den45 = self.cos45 * self.cos45 - 1.0
        self.kk = float(k @ k)
        self.a56 = float(a5 @ a6)
        a56x = np.cross(a5, a6)
        self.k1, self.k2 = float(a4 @ a56x), float(k @ a56x)
        self.a46, self.k6 = float(a4 @ a6), float(k @ a6)
        self.ref6 = tuple(float(x) for x in B @ ref6)
        self.ref6x = tuple(float(x) for x in B @ np.cross(a6, ref6))
        # the pose's constant vectors, in the frame's own axes at q = 0
        Rf = geo.frame_rotation
        self.pose_vectors = np.array(
            [Rf.T @ (geo.frame_position - c0), Rf.T @ a6, Rf.T @ ref6]
        ).T  # columns: wrist lever, a6, ref6
        self.o1 = o[0].copy()
        self.scale = geo.scale


def _pose_terms(K: _Constants, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Per pose the 21 dot products the closed form starts from: (N, 3, 7) rows v, g6, gr
    (the wrist centre from joint 1, and a_6, ref_6 turned by Rg) times the columns of M."""
    X = R @ K.pose_vectors  # (N, 3, 3): columns R d', R a6', R r'
    v = p - K.o1 - X[:, :, 0]
    return np.stack([v @ K.M, X[:, :, 1] @ K.M, X[:, :, 2] @ K.M], axis=1)


def _in_basis(K: _Constants, G, c, s):
    """Rot(a1, -q1) g in the basis (e1, e2, n), from g's dot products G (c, s: of q1)."""
    ga1 = G[0]
    out = []
    for j in range(3):
        ae = K.a1e[j]
        out.append(ga1 * ae + c * (G[1 + j] - ga1 * ae) + s * G[4 + j])
    return out


def _shoulder(K: _Constants, V, s1: float, m):
    """q1 of the label s1, its cos and sin, the planar target D, and the reach figures
    |C1 / rho1|, rho1, |C1|."""
    va1 = V[0]
    A1 = V[3] - va1 * K.a1e[2]
    B1 = V[6]
    C1 = K.c0n - va1 * K.a1e[2]
    rho1 = m.hypot(A1, B1)
    q1 = m.atan2(B1, A1) + s1 * m.acos(m.div(C1, rho1))
    c, s = m.cos(q1), m.sin(q1)
    D1 = K.o12[0] + va1 * K.a1e[0] + c * (V[1] - va1 * K.a1e[0]) + s * V[4]
    D2 = K.o12[1] + va1 * K.a1e[1] + c * (V[2] - va1 * K.a1e[1]) + s * V[5]
    return q1, c, s, D1, D2, abs(m.div(C1, rho1)), rho1, abs(C1)


def _elbow(K: _Constants, D1, D2, s3: float, m):
    """q2, q3 of the label s3 and q2 + psi (the planar arm's total turn), reach figure."""
    C3 = 0.5 * (D1 * D1 + D2 * D2 - K.uu - K.ww)
    psi = K.phi3 + s3 * m.acos(C3 / K.rho3)
    cp, sp = m.cos(psi), m.sin(psi)
    (u1, u2), (w1, w2) = K.u, K.w
    x1 = u1 + w1 * cp - w2 * sp
    x2 = u2 + w1 * sp + w2 * cp
    q2 = m.atan2(x1 * D2 - x2 * D1, x1 * D1 + x2 * D2)
    return q2, K.s3 * psi, q2 + psi, abs(C3 / K.rho3)


def _wrist(K: _Constants, t, f, sw: float, m):
    """q4, q5, q6 of the label sw from W a6 = t and W ref6 = f (basis components), and the
    lever of q4 (0 at the wrist singularity) and gamma^2 (< 0: no wrist solution)."""
    ta4, ta5, tk = _dot(t, K.A4), _dot(t, K.A5), _dot(t, K.K)
    cos45 = K.cos45
    alpha = (cos45 * K.a56 - ta4) / K.den45
    beta = (cos45 * ta4 - K.a56) / K.den45
    g2 = (1.0 - alpha * alpha - beta * beta - 2.0 * alpha * beta * cos45) / K.kk
    gamma = sw * m.sqrt(m.pos(g2))
    za4 = alpha + beta * cos45
    q5 = m.atan2(alpha * K.k1 + gamma * K.k2,
                 alpha * K.a46 + beta * K.a56 + gamma * K.k6 - K.a56 * (alpha * cos45 + beta))
    q4 = m.atan2(beta * tk + gamma * (cos45 * ta4 - ta5),
                 alpha * ta4 + beta * ta5 + gamma * tk - za4 * ta4)  # fmt: skip
    lever = m.sqrt(m.pos(1.0 - za4 * za4))
    c4, s4, c5, s5 = m.cos(q4), m.sin(q4), m.cos(q5), m.sin(q5)
    back = _rodrigues(K.A5, _rodrigues(K.A4, f, c4, -s4), c5, -s5)
    q6 = m.atan2(_dot(back, K.ref6x), _dot(back, K.ref6))
    return q4, q5, q6, lever, g2


def _arm(K: _Constants, T, s1: float, s3: float, sw: float, m, stage=None):
    """The candidate of one label triple from the pose terms T = (V, G6, GR) (each 7 dot
    products): (q1..q6, problem figures). ``stage`` caches the shoulder and elbow stages."""
    V, G6, GR = T
    key1 = ("s", s1)
    if stage is not None and key1 in stage:
        sh = stage[key1]
    else:
        q1, c, s, D1, D2, r1, rho1, c1 = _shoulder(K, V, s1, m)
        sh = (q1, c, s, D1, D2, r1, rho1, c1, _in_basis(K, G6, c, s), _in_basis(K, GR, c, s))
        if stage is not None:
            stage[key1] = sh
    q1, _c, _s, D1, D2, r1, rho1, c1, y6, yr = sh
    key2 = ("e", s1, s3)
    if stage is not None and key2 in stage:
        el = stage[key2]
    else:
        q2, q3, q23, r3 = _elbow(K, D1, D2, s3, m)
        c23, s23 = m.cos(q23), m.sin(q23)
        t = (y6[0] * c23 + y6[1] * s23, -y6[0] * s23 + y6[1] * c23, y6[2])
        f = (yr[0] * c23 + yr[1] * s23, -yr[0] * s23 + yr[1] * c23, yr[2])
        el = (q2, q3, r3, t, f)
        if stage is not None:
            stage[key2] = el
    q2, q3, r3, t, f = el
    q4, q5, q6, lever, g2 = _wrist(K, t, f, sw, m)
    # the reach figures: rho1 and |C1| of the shoulder equation, |D| of the planar arm
    return (q1, q2, q3, q4, q5, q6), (c1, rho1, r3, lever, g2), (rho1, c1, m.hypot(D1, D2))


LABELS = tuple((s1, s3, sw) for s1 in (1.0, -1.0) for s3 in (1.0, -1.0) for sw in (1.0, -1.0))
"""The eight branches: shoulder, elbow and wrist labels (+-1 each)."""


def _problem(K: _Constants, figures: tuple, m_np: bool):
    """0: a solution; 1: out of reach; 2: shoulder singular; 3: wrist singular, from a
    candidate's figures (|C1|, rho1, |C3 / rho3|, lever, gamma^2). The shoulder is out of
    reach where the lateral offset |C1| exceeds rho1 (beyond rounding)."""
    c1, rho1, r3, lever, g2 = figures
    far = _REACH_RTOL * K.scale
    if m_np:
        code = np.zeros(np.shape(rho1), dtype=np.int8)
        code[lever < SINGULAR_TOL] = 3
        code[rho1 < SINGULAR_TOL * K.scale] = 2
        code[(c1 - rho1 > far) | (r3 > 1.0 + _REACH_RTOL) | (g2 < -_REACH_RTOL)] = 1
        return code
    if c1 - rho1 > far or r3 > 1.0 + _REACH_RTOL or g2 < -_REACH_RTOL:
        return 1
    if rho1 < SINGULAR_TOL * K.scale:
        return 2
    return 3 if lever < SINGULAR_TOL else 0


@dataclass
class Candidates:
    """The closed-form solutions of N poses for some labels: q (N, L, 6), and per pose and
    candidate why it is not a solution (0: it is; 1: out of reach; 2: shoulder singular;
    3: wrist singular), with the reach figures (N, 4): the wrist centre's distance term rho1
    and the lateral offset |C1| of the shoulder equation, the wrist centre's distance |D|
    from joint 2 in the arm's plane for either shoulder branch."""

    q: np.ndarray
    problem: np.ndarray
    reach: np.ndarray


def candidates(
    K: _Constants, p: np.ndarray, R: np.ndarray, labels: tuple = LABELS
) -> Candidates:
    """The closed-form solutions of frame poses p (N, 3), R (N, 3, 3) for each label."""
    T = np.ascontiguousarray(_pose_terms(K, p, R).transpose(1, 2, 0))  # (3, 7, N)
    N = p.shape[0]
    q = np.empty((N, len(labels), 6))
    problem = np.empty((N, len(labels)), dtype=np.int8)
    reach = np.zeros((N, 4))
    stage: dict = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        for j, (s1, s3, sw) in enumerate(labels):
            qs, figures, (rho1, c1, dist) = _arm(K, T, s1, s3, sw, _NumpyMath, stage)
            for i in range(6):
                q[:, j, i] = qs[i]
            problem[:, j] = _problem(K, figures, True)
            reach[:, 0], reach[:, 1] = rho1, c1
            reach[:, 2 if s1 > 0 else 3] = dist
    return Candidates(q, problem, reach)


def nearest_turn(q: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """q moved by whole turns to the angle nearest seed, entry by entry."""
    return q + _TWO_PI * np.round((seed - q) / _TWO_PI)


JUMP_RAD = 0.25
"""Largest joint change [rad] between consecutive samples of a path (or from the seed of a
single call) that keeps the branch: beyond it the path crosses a singularity between two
samples (an error), or a single call looks at every branch for the nearest."""


class SphericalWristIk:
    """Closed-form IK of a chain with a spherical wrist (module docstring).

    Parameters
    ----------
    chain : SerialChain of six revolute joints
    geometry : WristGeometry or None (computed from the chain)
    tol_position, tol_rotation : float > 0, the pose error a path's solutions must meet
        [m, rad] (Newton steps on the exact chain until they do)

    Raises
    ------
    KinematicsError
        The chain has no spherical wrist (``wrist_geometry`` is None).
    """

    max_newton = 6

    def __init__(
        self,
        chain: SerialChain,
        geometry: WristGeometry | None = None,
        *,
        tol_position: float = 1e-10,
        tol_rotation: float = 1e-10,
    ) -> None:
        geo = geometry if geometry is not None else wrist_geometry(chain)
        if geo is None:
            raise KinematicsError(
                f"the chain to {chain.frame!r} has no spherical wrist: use the numeric IK"
            )
        self.chain = chain
        self.geometry = geo
        self._K = _Constants(geo)
        self.tol_position = float(tol_position)
        self.tol_rotation = float(tol_rotation)
        self.newton_steps = 0
        """Newton steps the last ``solve`` needed (0 where the closed form met the tolerance)."""
        self.labels = LABELS[0]
        """The branch (shoulder, elbow, wrist labels) of the last solution."""

    # ---- errors ---------------------------------------------------------------------------
    def _raise(self, p: np.ndarray, R: np.ndarray, code: int, reach: np.ndarray) -> None:
        pose = f"pose p = {np.round(p, 12).tolist()} m, R = {np.round(R, 12).tolist()}"
        names = self.chain.names
        if code == 1:
            K = self._K
            rho1, c1 = reach[0], reach[1]
            if c1 - rho1 > _REACH_RTOL * K.scale:
                why = (f"the wrist centre is {rho1:.4g} m from the axis of joint {names[0]!r} "
                       f"(across the arm's plane), closer than the arm's lateral offset "
                       f"{c1:.4g} m")  # fmt: skip
            else:
                lo = abs(math.sqrt(K.uu) - math.sqrt(K.ww))
                hi = math.sqrt(K.uu) + math.sqrt(K.ww)
                d = reach[2] if abs(reach[2] - 0.5 * (lo + hi)) < abs(reach[3] - 0.5 * (lo + hi)) \
                    else reach[3]  # fmt: skip
                if d > hi * (1 + _REACH_RTOL) or d < lo * (1 - _REACH_RTOL):
                    why = (f"the wrist centre is {d:.6g} m from joint {names[1]!r} in the arm's "
                           f"plane, the arm reaches {lo:.6g} to {hi:.6g} m")  # fmt: skip
                else:
                    why = "the orientation is beyond the wrist's reach"
            raise KinematicsError(f"{pose} is out of reach: {why}")
        if code == 2:
            raise KinematicsError(
                f"{pose} is at a shoulder singularity: the wrist centre lies on the axis of "
                f"joint {self.chain.names[0]!r}, joint 1 is not determined"
            )
        raise KinematicsError(
            f"{pose} is at a wrist singularity: the axes of joints {self.chain.names[3]!r} "
            f"and {self.chain.names[5]!r} are aligned, only q4 + q6 is determined"
        )

    # ---- one pose -------------------------------------------------------------------------
    def _nearest(self, p: np.ndarray, R: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Every branch of one pose; the solution nearest the seed (raises if none)."""
        cand = candidates(self._K, p[None, :], R[None, :, :])
        qq = nearest_turn(cand.q[0], seed[None, :])
        dist = ((qq - seed) ** 2).sum(axis=1)
        dist[cand.problem[0] == 1] = np.inf
        b = int(np.argmin(dist))
        if cand.problem[0, b]:
            self._raise(p, R, int(cand.problem[0, b]), cand.reach[0])
        self.labels = LABELS[b]
        return qq[b]

    def solve_one(self, p: ArrayLike, R: ArrayLike, seed: ArrayLike) -> np.ndarray:
        """Joint positions (6,) for one pose: the last call's branch if that solution is
        within JUMP_RAD of ``seed`` in every joint, else the branch nearest the seed.

        The pose error is not checked here (Kinematics.ik checks it with pinocchio).
        """
        p = np.asarray(p, dtype=float).reshape(3)
        R = np.asarray(R, dtype=float).reshape(3, 3)
        seed = np.asarray(seed, dtype=float).reshape(6)
        K = self._K
        X = (R @ K.pose_vectors).T  # rows: R d', R a6', R r'
        X[0] = p - K.o1 - X[0]
        T = (X @ K.M).tolist()
        s1, s3, sw = self.labels
        qs, figures, _ = _arm(K, T, s1, s3, sw, _FloatMath)
        if _problem(K, figures, False) == 0:
            q = []
            for x, x0 in zip(qs, seed.tolist()):  # noqa: B905 - six each
                x += _TWO_PI * round((x0 - x) / _TWO_PI)
                if abs(x - x0) > JUMP_RAD:
                    break
                q.append(x)
            else:
                return np.array(q)
        return self._nearest(p, R, seed)

    def solve_each(self, p: ArrayLike, R: ArrayLike, seeds: ArrayLike) -> np.ndarray:
        """Joint rows (N, 6) for N unrelated poses, each the branch nearest its own seed row
        (N, 6), at once; checked on the exact chain as :meth:`solve` checks a path.

        Raises
        ------
        KinematicsError
            A pose is out of reach or singular (naming the first such pose).
        """
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
        seeds = np.asarray(seeds, dtype=float).reshape(-1, 6)
        cand = candidates(self._K, p, R)
        qq = nearest_turn(cand.q, seeds[:, None, :])
        dist = ((qq - seeds[:, None, :]) ** 2).sum(axis=2)
        dist[cand.problem == 1] = np.inf
        best = np.argmin(dist, axis=1)
        rows = np.arange(p.shape[0])
        bad = np.flatnonzero(cand.problem[rows, best])
        if bad.size:
            k = int(bad[0])
            self._raise(p[k], R[k], int(cand.problem[k, best[k]]), cand.reach[k])
        return self._newton(qq[rows, best], p, R)

    # ---- a path ---------------------------------------------------------------------------
    def solve(self, p: ArrayLike, R: ArrayLike, seed: ArrayLike) -> np.ndarray:
        """Joint rows (N, 6) for poses p (N, 3), R (N, 3, 3) along a path.

        The first pose takes the branch nearest ``seed`` (6,), every later one the same
        branch, each angle moved by whole turns onto the sample before it.

        Raises
        ------
        KinematicsError
            A pose is out of reach or singular (naming the first such pose), a joint jumps
            by more than JUMP_RAD between two samples (a singularity between them), or
            Newton steps on a non-ideal geometry do not reach the tolerances.
        """
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
        seed = np.asarray(seed, dtype=float).reshape(6)
        N = p.shape[0]
        if N == 0:
            return np.empty((0, 6))
        self._nearest(p[0], R[0], seed)
        cand = candidates(self._K, p, R, (self.labels,))
        raw = cand.q[:, 0]
        bad = np.flatnonzero(cand.problem[:, 0])
        if bad.size:
            k = int(bad[0])
            self._raise(p[k], R[k], int(cand.problem[k, 0]), cand.reach[k])
        # integer turns: the angles keep their digits
        turns = np.round((seed - raw[0]) / _TWO_PI) - np.concatenate(
            [np.zeros((1, 6)), np.cumsum(np.round(np.diff(raw, axis=0) / _TWO_PI), axis=0)]
        )
        q = raw + _TWO_PI * turns
        if N > 1:
            step = np.abs(np.diff(q, axis=0)).max(axis=1)
            k = int(np.argmax(step))
            if step[k] > JUMP_RAD:
                raise KinematicsError(
                    f"pose p = {p[k + 1].tolist()} m: the joints jump by {step[k]:.3g} rad from "
                    f"the sample before (p = {p[k].tolist()} m): the path passes a "
                    "singularity between them"
                )
        return self._newton(q, p, R)

    def pose_errors(self, q: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Pose errors (N, 6): p - p(q) and the world rotation vector from R(q) to R."""
        poses = self.chain.poses(q)
        err = np.empty((q.shape[0], 6))
        err[:, :3] = p - poses.position
        err[:, 3:] = rotation_vectors(R @ poses.rotation.transpose(0, 2, 1))
        return err

    def _newton(self, q: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Newton steps on the exact chain until every pose meets the tolerances (none on
        an ideal geometry, where the closed form meets them)."""
        todo = np.arange(q.shape[0])
        for it in range(self.max_newton + 1):
            err = self.pose_errors(q[todo], p[todo], R[todo])
            ok = (np.linalg.norm(err[:, :3], axis=1) <= self.tol_position) & (
                np.linalg.norm(err[:, 3:], axis=1) <= self.tol_rotation
            )
            todo = todo[~ok]
            if todo.size == 0:
                self.newton_steps = it
                return q
            if it == self.max_newton:
                break
            if it == 0:
                q = q.copy()
            J = self.chain.jacobians(q[todo])
            q[todo] += np.linalg.solve(J, err[~ok][:, :, None])[:, :, 0]
        k = int(todo[0])
        raise KinematicsError(
            f"pose p = {p[k].tolist()} m: Newton steps on the exact chain did not reach the "
            f"tolerance in {self.max_newton} steps (the wrist axes miss one point by "
            f"{self.geometry.wrist_offset_m:.3g} m)"
        )
