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
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from cosim.engine.blocks import AdapterError
from cosim.engine.traces import release_memory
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

    def planned(self, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, s_dot, s_ddot) of rows 0 .. rows - 1, the very values the run gives (each
        row by the same evaluation as the loop's): for PathIk.plan."""
        rows = int(rows)
        if self.samples is not None:  # the rows themselves, then at rest at the last s
            m = self.samples.shape[0]
            out = np.zeros((rows, 3))
            k = min(rows, m)
            out[:k] = self.samples[:k]
            out[k:, 0] = self.samples[-1, 0]
            return out[:, 0], out[:, 1], out[:, 2]
        assert self.profile is not None and self.h is not None  # given together
        ev, h = self.profile.eval, self.h
        s, sd, sdd = zip(*(ev(n * h) for n in range(rows)), strict=True)
        return np.array(s, dtype=float), np.array(sd, dtype=float), np.array(sdd, dtype=float)


_PLAN_BLOCK = 4096  # rows PathIk.plan solves at once


@dataclass(frozen=True)
class _Plan:
    """PathIk's planned rows: their input keys (segment, s, s_dot, s_ddot), joint rows and
    outputs (q_ref, v_ff, a_ff, position side by side, as PathIk's output vector)."""

    rows: int
    keys: np.ndarray  # (rows, 4): segment, s, s_dot, s_ddot
    q: np.ndarray
    out: np.ndarray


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
        # the outputs are views of one vector (a planned row is one copy); the input
        # arrays are read where they are (the master writes them in place)
        self._out = np.zeros(3 * nq + 3)
        out = self.outputs
        out["q_ref"], out["v_ff"] = self._out[:nq], self._out[nq : 2 * nq]
        out["a_ff"], out["position"] = self._out[2 * nq : 3 * nq], self._out[3 * nq :]
        ins = self.inputs
        self._in = (ins.get("segment"), ins["s"], ins["s_dot"], ins["s_ddot"])
        self._q0 = q_warm
        self._q = q_warm.copy()
        self._last: tuple[int, float, float, float] | None = None
        self._h = 0.0
        self._plan: _Plan | None = None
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
        seg, s_in, sd_in, sdd_in = self._in
        i = int(seg[0]) if seg is not None else 0
        s = float(s_in[0])
        key = (i, s, float(sd_in[0]), float(sdd_in[0]))
        if key == self._last:
            return  # same inputs, same outputs: a command at rest costs no IK
        self._last = key
        plan = self._plan
        if plan is not None and n < plan.rows and plan.keys[n].tolist() == list(key):
            self._out[:] = plan.out[n]  # q_ref, v_ff, a_ff, position: one copy
            self._q = plan.q[n]  # read-only here: every update makes a new array
            return
        path = self.paths[i]
        if not self.rates:
            p, R = path.pose(s)
            self._q = self.kinematics.ik(p, R, self._q)  # KinematicsError names the pose
            self.outputs["q_ref"][:] = self._q
            self.outputs["position"][:] = p
            return
        p, R, dp, ddp, w_s = self._pose_rates(path, s)
        if self._h and self.kinematics.closed_form is None:
            # warm start from the previous sample's Taylor step: one Newton step instead
            # of three, the same solution to the IK tolerance (the closed form takes the
            # branch nearest the last sample as it is)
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

    def plan(
        self,
        s: ArrayLike,
        s_dot: ArrayLike,
        s_ddot: ArrayLike,
        segment: ArrayLike | None = None,
    ) -> None:
        """Compute the outputs of rows whose inputs are known ahead (row n: s[n], ...).

        The IK of each run of one segment is solved at once (Kinematics.ik_path: the branch
        of the row before, the first from q_warm), the rates by the same chain rule as
        :meth:`compute_outputs`. Raises what the IK raises (KinematicsError naming the
        pose); a model without a serial-chain form plans nothing (rows are computed as
        they come).
        """
        kin = self.kinematics
        if kin.chain is None:
            self._plan = None
            return
        s = np.asarray(s, dtype=float).reshape(-1)
        sd = np.asarray(s_dot, dtype=float).reshape(-1)
        sdd = np.asarray(s_ddot, dtype=float).reshape(-1)
        N = s.size
        seg = np.zeros(N, dtype=int) if segment is None else np.asarray(segment).astype(int)
        if not (sd.size == sdd.size == seg.size == N):
            raise AdapterError(f"plan: s, s_dot, s_ddot, segment of {N}, {sd.size}, "
                               f"{sdd.size}, {seg.size} rows")  # fmt: skip
        # the rows after the last change of input and one more: a row with the inputs of
        # the row before costs no IK (compute_outputs), so a long hold plans nothing
        keys = np.stack([seg.astype(float), s, sd, sdd], axis=1)
        changed = np.flatnonzero(np.any(keys[1:] != keys[:-1], axis=1))
        N = min(N, (int(changed[-1]) + 1 if changed.size else 0) + 2)
        keys, s, sd, sdd, seg = keys[:N], s[:N], sd[:N], sdd[:N], seg[:N]
        nq = kin.nq
        # one output array (q_ref, v_ff, a_ff, position side by side), filled in place
        out = np.zeros((N, 3 * nq + 3))
        q, vff, aff = (out[:, k * nq : (k + 1) * nq] for k in range(3))
        pos = out[:, 3 * nq :]
        seed = self._q0
        bounds = np.flatnonzero(np.diff(seg)) + 1
        for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, N], strict=True):
            path = self.paths[int(seg[lo])]
            # in blocks of at most _PLAN_BLOCK rows (the vectorised IK's temporaries stay
            # small however long the run): a later block solved from the row before it, on
            # its branch, and that row dropped, as the whole run of rows at once
            for b in range(lo, hi, _PLAN_BLOCK):
                e = min(b + _PLAN_BLOCK, hi)
                rows, first = slice(b, e), b - (b > lo)
                p, R, dp, ddp, w_s = self._pose_rates_rows(path, s[first:e])
                q[rows] = kin.ik_path(p, R, seed)[b - first :]
                seed = q[e - 1]
                pos[rows] = p[b - first :]
                if self.rates:
                    self._rates_rows(q[rows], dp[b - first :], ddp[b - first :], w_s, sd[rows],
                                     sdd[rows], vff[rows], aff[rows])  # fmt: skip
        keys = keys.copy()  # the input keys as one array (a list of tuples: 10 MB a minute)
        keys.setflags(write=False)
        out.setflags(write=False)
        self._plan = _Plan(N, keys, out[:, :nq], out)
        release_memory()  # the IK's temporaries: the heap back before the run grows

    def _pose_rates_rows(self, path, s: np.ndarray):
        """_pose_rates of many s at once (the same stencil and formulas)."""
        e = self._e if self.rates else 1e-4
        N = s.size
        s0 = np.minimum(np.maximum(s, e), 1.0 - e)
        pts = path.positions(np.concatenate([s, s0 - e, s0 + e]))
        p, lo, hi = pts[:N], pts[N : 2 * N], pts[2 * N :]
        dp = (hi - lo) / (2 * e)
        ps0 = p.copy()
        off = s0 != s
        if np.any(off):
            ps0[off] = path.positions(s0[off])
        ddp = (hi - 2 * ps0 + lo) / (e * e)
        if not self.rates:
            return p, path.rotations(s), dp, ddp, np.zeros(3)
        w = self._w_s[id(path)]
        R0 = self._R0[id(path)]
        rod = self._rodrigues.get(id(path))
        R = np.broadcast_to(R0, (N, 3, 3)).copy()
        if rod is not None:
            wn, K, KK = rod
            th = wn * s
            turn = th != 0.0
            if np.any(turn):
                t = th[turn][:, None, None]
                R[turn] = (self._eye3 + np.sin(t) * K + (1.0 - np.cos(t)) * KK) @ R0
        return p, R, dp, ddp, w

    def _rates_rows(self, q, dp, ddp, w_s, sd, sdd, vff, aff) -> None:
        """q' = J^-1 twist, q'' = J^-1 (twist' - dJ/dt q') on the moving rows, into vff, aff."""
        moving = (sd != 0.0) | (sdd != 0.0)
        if not np.any(moving):
            return
        chain = self.kinematics.chain
        assert chain is not None  # plan() plans only with a serial chain
        poses = chain.poses(q[moving])
        J = chain.jacobian_of(poses)
        sdm, sddm = sd[moving][:, None], sdd[moving][:, None]
        twist = np.concatenate([dp[moving] * sdm, w_s * sdm], axis=1)
        qd = np.linalg.solve(J, twist[:, :, None])[:, :, 0]
        drift = chain.drift_of(poses, qd)
        twist[:, :3] = ddp[moving] * sdm * sdm + dp[moving] * sddm - drift[:, :3]
        twist[:, 3:] = w_s * sddm - drift[:, 3:]
        vff[moving] = qd
        aff[moving] = np.linalg.solve(J, twist[:, :, None])[:, :, 0]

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

    def measure(self, q_link: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the block gives for these rows of link angles (N, nq), in one pass:
        (p, p_true) (N, 3) each, the noise drawn in row order from the generator as the
        block draws it row by row (call ``reset`` first, then the blocks of a run in order).
        For a tracker whose output feeds nothing in the loop (the run's): measured after
        the run on the recorded link angles."""
        p_true = self.kinematics.positions(np.asarray(q_link, dtype=float))
        if not self.sigma:
            return p_true.copy(), p_true
        return p_true + self._rng.normal(0.0, self.sigma, p_true.shape), p_true


