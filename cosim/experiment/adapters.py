"""Python blocks that wire the product into a co-simulation: planners, path map + IK, sensors.

Every class here follows zts_fmu.blocks.contract (named ports, reset, step at a fixed h, time as
the step count n). The wiring of the runner's zero-time-delay variant, clock-driven form::

    planner.s, s_dot --> shaper.s_planner, s_dot_planner (ZeroDelayShaper, clock form)
    shaper.tau_request --> planner.tau
    shaper.s, s_dot, s_ddot --> path_ik --q_ref, v_ff, a_ff--> plant --q_link--> tracker --p-->

Port names follow one convention, the FMUs' (zts_fmu.blocks.contract.PORT_NAMES): arc length
``s``, ``s_dot``, ``s_ddot``; joint setpoints ``q_ref``, ``v_ff``, ``a_ff``; joint state
``q_link``, ``qd_link``.

``planner`` and ``path_ik`` are feedthrough (static maps of their inputs); ``shaper.tau_request``
is state-only, so the loop through the planner is not algebraic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from cosim.engine.blocks import AdapterError
from zts_fmu.blocks.contract import Block, Port, StepStatus

if TYPE_CHECKING:
    from zts_fmu.motion.kinematics import Kinematics
    from zts_fmu.motion.paths import Path
    from zts_fmu.motion.profiles import Profile

__all__ = [
    "AdapterError",
    "ProfilePlanner",
    "ProfileSource",
    "PathIk",
    "TcpTracker",
]


class ProfilePlanner(Block):
    """The planner of the clock-driven shaper: answers s(tau) and ds/dtau for a given tau.

    Ports: input ``tau`` [s] (planner time asked for); outputs ``s`` [1] and
    ``s_dot`` [1/s], feedthrough of ``tau`` (a static map: no state).

    Parameters
    ----------
    profile : zts_fmu.motion.profiles.Profile, the planned rest-to-rest s(tau)
    """

    def __init__(self, profile: Profile, name: str = "planner") -> None:
        super().__init__(
            name,
            input_ports={"tau": Port(1, default=(0.0,), unit="s")},
            output_ports={"s": Port(1, unit="1"), "s_dot": Port(1, unit="1/s")},
            feedthrough={"s": ("tau",), "s_dot": ("tau",)},
        )
        self.profile = profile
        self._eval = profile.eval

    def compute_outputs(self, n: int) -> None:
        s, sd, _ = self._eval(float(self.inputs["tau"][0]))
        self.outputs["s"][0] = s
        self.outputs["s_dot"][0] = sd

    def reset(self) -> None:
        self.compute_outputs(0)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


class ProfileSource(Block):
    """An unshaped (or offline-shaped) arc-length command: s, sd, sdd at t_n = n h.

    State-only outputs (the planner's clock is the step count). Either a profile
    (``eval(t) -> (s, sd, sdd)``, sampled at t_n = n h) or sampled arrays (m, 3), held at
    their last s (at rest) after the last row.
    """

    def __init__(
        self,
        profile: Profile | None = None,
        *,
        h: float | None = None,
        samples: np.ndarray | None = None,
        name: str = "source",
    ) -> None:
        if profile is not None and not (h is not None and h > 0):
            raise AdapterError(f"ProfileSource with a profile needs the step h > 0, got {h!r}")
        if (profile is None) == (samples is None):
            raise AdapterError("ProfileSource needs exactly one of a profile or samples (m, 3)")
        if samples is not None:
            samples = np.asarray(samples, dtype=float)
            if samples.ndim != 2 or samples.shape[1] != 3 or samples.shape[0] < 1:
                raise AdapterError(
                    f"samples must have shape (m, 3) for s, sd, sdd, got {samples.shape}"
                )
        super().__init__(
            name,
            output_ports={
                "s": Port(1, unit="1"),
                "s_dot": Port(1, unit="1/s"),
                "s_ddot": Port(1, unit="1/s^2"),
            },
        )
        self.profile = profile
        self.samples = samples
        self.h = h

    def _write(self, n: int) -> None:
        if self.samples is not None:
            row = self.samples[min(n, self.samples.shape[0] - 1)]
            if n >= self.samples.shape[0]:
                row = (row[0], 0.0, 0.0)  # held at rest after the last sample
            s, sd, sdd = row
        else:
            s, sd, sdd = self.profile.eval(n * self.h)  # type: ignore[operator, union-attr]  # h given with a profile
        self.outputs["s"][0] = s
        self.outputs["s_dot"][0] = sd
        self.outputs["s_ddot"][0] = sdd

    def reset(self) -> None:
        self._write(0)

    def step(self, n: int, h: float) -> int:
        self._write(n + 1)
        return StepStatus.OK


class PathIk(Block):
    """Path map and inverse kinematics: s, dS/dt, d2S/dt2 -> joint setpoints q, q', q''.

    Ports: inputs ``s`` [1], ``s_dot`` [1/s] and ``s_ddot`` [1/s^2] (default 0) and, with several
    paths, ``segment`` (which path); outputs ``q_ref`` [rad], ``v_ff`` [rad/s], ``a_ff``
    [rad/s^2] and ``position`` [m], feedthrough of the inputs. IK is warm-started from the
    previous sample (the first from ``q_warm``). The rates follow the chain rule through
    the path: the TCP twist is (dp/ds, w_s) dS/dt, so q' = J^-1 twist, and
    q'' = J^-1 (twist' - dJ/dt q'), with dJ/dt q' the frame's classical acceleration at
    zero q'' (pinocchio); d2p/ds2 by a central difference of the path's tangent.

    Parameters
    ----------
    paths : one path or a sequence of paths, each with ``pose(s) -> (p (3,), R (3, 3))``,
        ``tangent(s) -> (1, 3)`` and ``angular_rate`` (3,) [rad per unit s]
    kinematics : zts_fmu.motion.kinematics.Kinematics
    q_warm : array (nq,), IK start of the first sample [rad]
    rates : bool, compute q' and q'' (False leaves them 0: cheaper)
    """

    def __init__(
        self,
        paths: Path | Sequence[Path],
        kinematics: Kinematics,
        q_warm: ArrayLike,
        name: str = "path_ik",
        rates: bool = True,
    ) -> None:
        paths = list(paths) if isinstance(paths, list | tuple) else [cast("Path", paths)]
        for i, p in enumerate(paths):
            if not callable(getattr(p, "pose", None)):
                raise AdapterError(f"path {i} has no pose(s) method")
        q_warm = np.array(q_warm, dtype=float).reshape(-1)
        if q_warm.size != kinematics.nq:
            raise AdapterError(
                f"q_warm has {q_warm.size} entries, the robot {kinematics.nq} joints"
            )
        inputs = {
            "s": Port(1, unit="1"),
            "s_dot": Port(1, default=(0.0,), unit="1/s"),
            "s_ddot": Port(1, default=(0.0,), unit="1/s^2"),
        }
        deps: tuple[str, ...] = ("s", "s_dot", "s_ddot")
        if len(paths) > 1:
            inputs["segment"] = Port(1, default=(0.0,))
            deps = deps + ("segment",)
        nq = kinematics.nq
        super().__init__(
            name,
            input_ports=inputs,
            output_ports={
                "q_ref": Port(nq, unit="rad"),
                "v_ff": Port(nq, unit="rad/s"),
                "a_ff": Port(nq, unit="rad/s^2"),
                "position": Port(3, unit="m"),
            },
            feedthrough={k: deps for k in ("q_ref", "v_ff", "a_ff", "position")},
        )
        self.paths = paths
        self.kinematics = kinematics
        self.rates = bool(rates)
        self._q0 = q_warm
        self._q = q_warm.copy()
        self._last: tuple[int, float, float, float] | None = None
        self._h = 0.0
        if self.rates:
            import pinocchio as pin

            self._pin = pin
            self._model = kinematics.model
            self._data = kinematics.model.createData()
            self._fid = kinematics.frame_id
            self._zero = np.zeros(nq)
            self._twist = np.zeros(6)
            self._e = 1e-4  # stencil half-width in s for dp/ds and d2p/ds2
            self._w_s = {
                id(p): np.asarray(getattr(p, "angular_rate", np.zeros(3)), dtype=float)
                for p in paths
            }
            self._R0 = {id(p): np.asarray(p.pose(0.0)[1], dtype=float) for p in paths}
            # Rodrigues' matrices of each path's constant rotation axis, made once
            self._rodrigues = {}
            for p in paths:
                w = self._w_s[id(p)]
                wn = float(np.linalg.norm(w))
                if wn == 0.0:
                    continue
                k = w / np.linalg.norm(w)
                K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
                self._rodrigues[id(p)] = (wn, K, K @ K)
            self._eye3 = np.eye(3)
            self._stencil = np.empty(3)
            from scipy.linalg.lapack import dgetrf, dgetrs

            self._dgetrf, self._dgetrs = dgetrf, dgetrs

    def _pose_rates(self, path, s: float):
        # One vectorised call for p(s) and a 3-point stencil: scipy's Slerp costs ~90 us a
        # call in a 1 kHz loop, so R(s) = exp(s [w_s]x) R(0) by Rodrigues (a slerp from R(0)
        # turns at the constant world rate w_s), cross-checked against path.rotations in tests.
        e = self._e
        s0 = min(max(s, e), 1.0 - e)
        st = self._stencil
        st[0], st[1], st[2] = s, s0 - e, s0 + e
        pts = path.positions(st)
        w = self._w_s[id(path)]
        R0 = self._R0[id(path)]
        rod = self._rodrigues.get(id(path))
        th = 0.0 if rod is None else rod[0] * s
        if rod is None or th == 0.0:
            R = R0
        else:
            _, K, KK = rod
            R = (self._eye3 + math.sin(th) * K + (1.0 - math.cos(th)) * KK) @ R0
        p = pts[0]
        dp = (pts[2] - pts[1]) / (2 * e)
        ps0 = pts[0] if s0 == s else path.positions(np.array([s0]))[0]
        ddp = (pts[2] - 2 * ps0 + pts[1]) / (e * e)
        return p, R, dp, ddp, w

    def compute_outputs(self, n: int) -> None:
        i = int(self.inputs["segment"][0]) if "segment" in self.inputs else 0
        s = float(self.inputs["s"][0])
        key = (i, s, float(self.inputs["s_dot"][0]), float(self.inputs["s_ddot"][0]))
        if key == self._last:
            return  # same inputs, same outputs: a command at rest costs no IK
        self._last = key
        path = self.paths[i]
        if not self.rates:
            p, R = path.pose(s)
            self._q = self.kinematics.ik(p, R, self._q)  # KinematicsError names the pose
            self.outputs["q_ref"][:] = self._q
            self.outputs["position"][:] = p
            return
        p, R, dp, ddp, w_s = self._pose_rates(path, s)
        if self._h:
            # warm start from the previous sample's Taylor step: one Newton step instead
            # of three, the same solution to the IK tolerance
            h = self._h
            self._q = self._q + h * self.outputs["v_ff"] + (0.5 * h * h) * self.outputs["a_ff"]
        self._q = self.kinematics.ik(p, R, self._q)
        self.outputs["q_ref"][:] = self._q
        self.outputs["position"][:] = p
        sd = float(self.inputs["s_dot"][0])
        sdd = float(self.inputs["s_ddot"][0])
        if sd == 0.0 and sdd == 0.0:
            self.outputs["v_ff"][:] = 0.0
            self.outputs["a_ff"][:] = 0.0
            return
        pin = self._pin
        J = self.kinematics.last_jacobian()  # at the solution just found: no recomputation
        # one LU factorisation of J for both solves (LAPACK getrf/getrs, as numpy's solve)
        lu, piv, info = self._dgetrf(J)
        if info != 0:
            raise np.linalg.LinAlgError("Singular matrix")  # what numpy's solve raises
        twist = self._twist
        twist[:3] = dp * sd
        twist[3:] = w_s * sd
        qd = self._dgetrs(lu, piv, twist)[0]
        # dJ/dt q': the frame's classical acceleration with q'' = 0
        pin.forwardKinematics(self._model, self._data, self._q, qd, self._zero)
        drift = pin.getFrameClassicalAcceleration(
            self._model, self._data, self._fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        twist[:3] = ddp * sd * sd + dp * sdd - drift.linear
        twist[3:] = w_s * sdd - drift.angular
        self.outputs["v_ff"][:] = qd
        self.outputs["a_ff"][:] = self._dgetrs(lu, piv, twist)[0]

    def reset(self) -> None:
        # at rest at the start pose: what a Jacobi master hands on before the first update
        self._q = self._q0.copy()
        self._last = None
        self._h = 0.0
        self.outputs["q_ref"][:] = self._q0
        self.outputs["position"][:] = self.paths[0].pose(0.0)[0]
        self.outputs["v_ff"][:] = 0.0
        self.outputs["a_ff"][:] = 0.0

    def step(self, n: int, h: float) -> int:
        self._h = h
        return StepStatus.OK


class TcpTracker(Block):
    """A laser tracker on the TCP: forward kinematics of the link angles plus white noise.

    Ports: input ``q_link`` [rad] (link-side joint angles); outputs ``p`` [m] (measured, with
    noise) and ``p_true`` [m] (noise-free), feedthrough of ``q_link``. The noise is Gaussian,
    independent per coordinate and sample, standard deviation ``noise_mm``, from a seeded
    generator that ``reset`` restarts (runs are reproducible).
    """

    def __init__(
        self, kinematics: Kinematics, noise_mm: float = 0.0, seed: int = 0, name: str = "tracker"
    ) -> None:
        noise = float(noise_mm)
        if not (np.isfinite(noise) and noise >= 0):
            raise AdapterError(f"tracker noise_mm = {noise_mm!r}: it must be a finite number >= 0")
        nq = kinematics.nq
        super().__init__(
            name,
            input_ports={"q_link": Port(nq, unit="rad")},
            output_ports={"p": Port(3, unit="m"), "p_true": Port(3, unit="m")},
            feedthrough={"p": ("q_link",), "p_true": ("q_link",)},
        )
        self.kinematics = kinematics
        self.sigma = noise * 1e-3
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    def compute_outputs(self, n: int) -> None:
        p = self.kinematics.position(self.inputs["q_link"], self.outputs["p_true"])
        if self.sigma:
            np.add(p, self._rng.normal(0.0, self.sigma, 3), out=self.outputs["p"])
        else:
            self.outputs["p"][:] = p

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def step(self, n: int, h: float) -> int:
        return StepStatus.OK


