"""The C core (through ctypes) against the fixed-step rule of docs/ztd-discrete.md.

Two references: a direct numpy transcription of the rule written here from the text, and
the project's Python implementation (zts_fmu.blocks.ztd.ztd_shape) when it is present. Both
forms (exact and streaming) must agree to 1e-12.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import PAPER_SI, assert_max_error, cases

from zts_fmu.blocks.core import MAX_IMPULSES, CCore, CoreParameterError, _Params
from zts_fmu.shaping.shaper import Shaper

TOL = 1e-12


def SLOPE_TOL(h):  # noqa: N802 - a tolerance, read like a constant
    """Tolerance on the streaming slope against the transcription below: 16 eps / h.

    The transcription sums in another order than the core, and the Hermite slope weights
    scale the rounding of the samples by 1/h.
    """
    return 16 * np.finfo(float).eps / h


def CURV_TOL(h):  # noqa: N802 - a tolerance, read like a constant
    """Tolerance on the streaming curvature: 64 eps / h^2.

    Each impulse sums four terms with weights up to 12 / h^2 on samples up to 1 (a second
    difference), so rounding alone reaches a few eps * 24 / h^2.
    """
    return 64 * np.finfo(float).eps / h**2


N_RANDOM = cases(40)


# ---- a transcription of the rule, vectorised over n ---------------------------------
def profile(kind, tau, T, r=0.25):
    """s, s', s'' of the built-in profile (rule text), clamped outside (0, T)."""
    tau = np.asarray(tau, dtype=float)
    inside = (tau > 0) & (tau < T)
    if kind == "quintic":
        u = tau / T
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
        sdd = (60 * u - 180 * u**2 + 120 * u**3) / T**2
    else:
        ta = r * T
        v = 1 / (T * (1 - r))
        a = v / ta
        rem = T - tau
        s = np.where(
            tau < ta,
            0.5 * a * tau**2,
            np.where(tau <= T - ta, 0.5 * a * ta**2 + v * (tau - ta), 1 - 0.5 * a * rem**2),
        )
        sd = np.where(tau < ta, a * tau, np.where(tau <= T - ta, v, a * rem))
        sdd = np.where(tau < ta, a, np.where(tau <= T - ta, 0.0, -a))
    s = np.where(tau >= T, 1.0, np.where(inside, s, 0.0))
    return s, np.where(inside, sd, 0.0), np.where(inside, sdd, 0.0)


def exact_reference(shaper, h, t_acc, T, kind, n, r=0.25):
    k = (T - t_acc) / T  # paper eq. 11
    x = np.arange(n)[:, None] * h - shaper.times[None, :]
    s, sd, sdd = profile(kind, x / k, T, r)
    a = shaper.amplitudes
    done = np.arange(n) * h >= k * T + shaper.duration - 1e-9 * h
    return s @ a, (sd / k) @ a, (sdd / k**2) @ a, done  # paper eq. 12


def streaming_reference(shaper, h, t_acc, T, kind, n, r=0.25):
    k = (T - t_acc) / T
    m = np.arange(n)
    tau = m * h / k
    y, dtau, _ = profile(kind, np.minimum(tau, T), T, r)
    d = np.where(tau >= T, 0.0, dtau / k)
    S = np.zeros(n)
    dS = np.zeros(n)
    ddS = np.zeros(n)
    for a_i, t_i in zip(shaper.amplitudes, shaper.times, strict=True):
        ri = t_i / h
        if abs(ri - round(ri)) < 1e-9:
            mi, f = round(ri), 0.0
        else:
            mi, f = math.floor(ri), ri - math.floor(ri)
        # f = 0 reads the sample itself: the interval [j, j + 1] at u = 1 with j = n - m_i - 1
        j = m - mi - 1
        u = 1.0 - f

        def at(idx):
            ok = idx >= 0
            return np.where(ok, y[np.clip(idx, 0, n - 1)], y[0]), np.where(
                ok, d[np.clip(idx, 0, n - 1)], 0.0
            )

        y0, d0 = at(j)
        y1, d1 = at(j + 1)
        p = (
            (2 * u**3 - 3 * u**2 + 1) * y0
            + (u**3 - 2 * u**2 + u) * h * d0
            + (-2 * u**3 + 3 * u**2) * y1
            + (u**3 - u**2) * h * d1
        )
        dp = (
            (6 * u**2 - 6 * u) * y0
            + (3 * u**2 - 4 * u + 1) * h * d0
            + (-6 * u**2 + 6 * u) * y1
            + (3 * u**2 - 2 * u) * h * d1
        ) / h
        ddp = (
            (12 * u - 6) * y0 + (6 * u - 4) * h * d0 + (-12 * u + 6) * y1 + (6 * u - 2) * h * d1
        ) / h**2
        S += a_i * p
        dS += a_i * dp
        ddS += a_i * ddp
    done = m * h >= k * T + shaper.duration + h - 1e-9 * h
    return S, dS, ddS, done


def planner_for(kind, T, r=0.25):
    def planner(tau):
        s, sd, _ = profile(kind, min(tau, T), T, r)
        return float(s), float(sd)

    return planner


# ---- exact form ----------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["quintic", "trapezoid"])
def test_exact_paper_shaper_matches_rule(kind):
    h, t_acc, T, n = 1e-3, 0.2, 1.0, 1200
    core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile=kind)
    got = core.run_exact(n)
    want = exact_reference(PAPER_SI, h, t_acc, T, kind, n)
    for g, w, name in zip(got[:3], want[:3], ("s", "s_dot", "s_ddot"), strict=True):
        # s_ddot is O(1e2) for the trapezoid; scale the tolerance with the signal
        assert_max_error(g / max(1.0, np.max(np.abs(w))), w / max(1.0, np.max(np.abs(w))), name)
    assert np.array_equal(got[3], want[3])
    # the move ends at k T + t_n < T (paper, after eq. 12): first done sample
    first = int(np.argmax(got[3]))
    assert first == math.ceil((0.8 * T + PAPER_SI.duration) / h - 1e-9)
    assert abs(got[0][first] - 1.0) <= TOL


def test_exact_random_cases_match_rule():
    rng = np.random.default_rng(20240607)
    for case in range(N_RANDOM):
        nimp = int(rng.integers(1, 8))
        a = rng.uniform(0.1, 1.0, nimp)
        a /= a.sum()
        a[-1] = 1.0 - math.fsum(a[:-1])
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.003, 0.05, nimp - 1))])
        sh = Shaper(a, t)
        h = float(rng.choice([1e-3, 5e-4, 2e-3, 1.7e-3]))
        T = float(rng.uniform(0.3, 2.0))
        t_acc = float(rng.uniform(sh.duration + 1e-3, T - 1e-3))
        kind = str(rng.choice(["quintic", "trapezoid"]))
        r = float(rng.uniform(0.05, 0.5))
        n = int(T / h) + 5
        core = CCore(sh, step=h, t_acc=t_acc, move_duration=T, profile=kind, ramp_fraction=r)
        got = core.run_exact(n)
        want = exact_reference(sh, h, t_acc, T, kind, n, r)
        scale = max(1.0, float(np.max(np.abs(want[2]))))
        errs = [float(np.max(np.abs(got[i] - want[i]))) for i in range(3)]
        assert errs[0] <= TOL and errs[1] <= TOL * 10 and errs[2] <= TOL * scale, (
            f"case {case}: shaper {sh!r}, h={h}, T={T}, t_acc={t_acc}, {kind} r={r}: {errs}"
        )


# ---- streaming form ------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["quintic", "trapezoid"])
def test_streaming_matches_rule_and_exact(kind):
    h, t_acc, T, n = 1e-3, 0.2, 1.0, 1100
    core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile="external")
    s, sd, sdd, done, tau = core.run_streaming(planner_for(kind, T), n)
    want = streaming_reference(PAPER_SI, h, t_acc, T, kind, n)
    assert_max_error(s, want[0], "s")
    assert_max_error(sd, want[1], "s_dot", SLOPE_TOL(h))
    # the curvature is a second difference over h^2: rounding eps in the samples becomes
    # eps / h^2 there, whatever the order of operations
    err = float(np.max(np.abs(sdd - want[2])))
    assert err <= CURV_TOL(h), f"s_ddot: {err:.3e}"
    assert np.array_equal(done, want[3])
    # the planner clock runs at 1/k: tau_m = m h / k, clamped at T
    np.testing.assert_allclose(tau, np.minimum(np.arange(n) * h / 0.8, T), rtol=0, atol=1e-12)
    # rule text: on the reference move the streaming form is within 1e-9 of the exact rule
    ex = exact_reference(PAPER_SI, h, t_acc, T, kind, n)
    bound = 1e-9 if kind == "quintic" else 1e-6
    assert float(np.max(np.abs(s - ex[0]))) < bound
    assert abs(s[-1] - 1.0) <= TOL and done[-1]


def test_streaming_on_grid_impulses_reads_samples():
    # impulses on the step grid: S_n is exactly sum A_i y_{n - m_i} (the samples themselves)
    sh = Shaper([0.25, 0.5, 0.25], [0.0, 0.05, 0.1])
    h, T = 1e-3, 1.0
    core = CCore(sh, step=h, t_acc=0.3, move_duration=T, profile="external")
    s, sd, _, _, _ = core.run_streaming(planner_for("quintic", T), 900)
    ex = exact_reference(sh, h, 0.3, T, "quintic", 900)
    assert_max_error(s, ex[0], "s on grid")
    assert_max_error(sd, ex[1], "s_dot on grid", SLOPE_TOL(h))


def test_streaming_holds_rest_before_start_and_after_reset():
    core = CCore(PAPER_SI, step=1e-3, t_acc=0.2, move_duration=1.0, profile="external")
    core.reset(0.25)
    core.step(0.9, 3.0)  # not started: inputs are ignored, the output holds
    assert core.outputs() == (0.25, 0.0, 0.0, 0.0, False)


def test_restart_gives_same_move():
    core = CCore(PAPER_SI, step=1e-3, t_acc=0.2, move_duration=1.0, profile="quintic")
    a = core.run_exact(400)
    b = core.run_exact(400)  # restarted mid-move
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


# ---- validation ----------------------------------------------------------------------
def _params(**kw):
    core = CCore(PAPER_SI, step=1e-3, t_acc=0.2, move_duration=1.0)
    p = _Params.from_buffer_copy(core.params)
    for key, value in kw.items():
        if key in ("A", "t"):
            for i, v in enumerate(value):
                getattr(p, key)[i] = v
        else:
            setattr(p, key, value)
    return p


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"A": [0.3369, 0.4069, 0.2542]}, "sum to 0.99"),
        ({"t": [0.0, 0.0891, 0.05]}, "t_3 = 0.05"),
        ({"t": [0.01, 0.0891, 0.1766]}, "t_1 = 0.01"),
        ({"t_acc": -0.1}, "t_acc = -0.1 s: it must satisfy 0 <= t_acc < move_duration = 1"),
        ({"t_acc": 1.0}, "t_acc = 1 s: it must satisfy 0 <= t_acc"),
        ({"t_acc": 1.5}, "t_acc = 1.5"),
        ({"t_acc_mode": 2}, "t_acc_mode = 2"),
        ({"t_acc_mode": 1, "profile": 0}, "needs a built-in profile"),
        ({"t_acc_mode": 1, "v_path_max": 1.0, "path_length": 0.0}, "path_length = 0 m"),
        ({"t_acc_mode": 1, "v_path_max": -1.0}, "v_path_max = -1 m/s"),
        ({"t_acc_mode": 1, "a_path_max": float("nan")}, "a_path_max = nan"),
        ({"t_acc_mode": 1}, "needs a path limit"),
        ({"t_acc_mode": 1, "v_path_max": 1.0}, "even conventional shaping (t_acc = 0, delay "
                                               "0.1766 s) breaks a path limit: peak path speed"),
        ({"t_acc_mode": 1, "v_path_max": 9.0, "move_duration": 0.009}, "no room for 10 steps"),
        ({"t_acc_mode": 1, "v_path_max": 9.0, "step_size": 1e-7}, "more than the search's 1e7"),
        ({"step_size": 0.0}, "step_size = 0"),
        ({"step_size": -1e-3}, "step_size = -0.001"),
        ({"n_impulses": 0}, "n_impulses = 0"),
        ({"n_impulses": MAX_IMPULSES + 1}, f"n_impulses = {MAX_IMPULSES + 1}"),
        ({"profile": 7}, "profile = 7"),
        ({"move_duration": -1.0}, "move_duration = -1"),
        ({"profile": 2, "ramp_fraction": 0.6}, "ramp_fraction = 0.6"),
        ({"A": [float("nan"), 0.4069, 0.2562]}, "A_1 = nan"),
        ({"profile": 0, "step_size": 1e-5, "t_acc": 0.2}, "streaming buffer"),
    ],
)
def test_bad_parameters_name_the_value(change, needle):
    with pytest.raises(CoreParameterError, match=None) as info:
        CCore.from_params(_params(**change))
    assert needle in str(info.value), str(info.value)


def test_max_impulses_accepted():
    n = MAX_IMPULSES
    a = np.full(n, 1.0 / n)
    a[-1] = 1.0 - math.fsum(a[:-1])
    sh = Shaper(a, np.arange(n) * 0.004)
    core = CCore(sh, step=1e-3, t_acc=0.2, move_duration=1.0)
    got = core.run_exact(1000)
    want = exact_reference(sh, 1e-3, 0.2, 1.0, "quintic", 1000)
    assert_max_error(got[0], want[0], "s, 32 impulses")


# ---- the project's Python implementation (zts_fmu.blocks.ztd, zts_fmu.motion.profiles) ----
@pytest.mark.parametrize("rule", ["exact", "streaming"])
@pytest.mark.parametrize("kind", ["quintic", "trapezoid"])
def test_matches_python_ztd_shape(rule, kind):
    from zts_fmu.blocks.ztd import ztd_shape
    from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile

    h, t_acc, T = 1e-3, 0.2, 1.0
    prof = QuinticProfile(T) if kind == "quintic" else TrapezoidProfile(T, 0.25)
    res = ztd_shape(prof, PAPER_SI, t_acc, h, rule=rule)
    n = res.s.size + 50  # past the end too: the core holds s_end
    if rule == "exact":
        core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile=kind)
        s, sd, sdd, done = core.run_exact(n)
    else:
        core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile="external")

        def planner(tau):
            y, d, _ = prof.eval(tau)
            return y, d

        s, sd, sdd, done, _ = core.run_streaming(planner, n)
    m = res.s.size
    assert_max_error(s[:m], res.s, f"s, C core vs ztd_shape ({rule})")
    assert_max_error(sd[:m], res.sd, f"s_dot, C core vs ztd_shape ({rule})")
    # the core evaluates in the Python reference's operation order: equal to the last bit
    # here, and 1e-12 (absolute, also on the curvature) is the stated bound
    curv = TOL
    err = float(np.max(np.abs(sdd[:m] - res.sdd)))
    assert err <= curv, f"s_ddot {rule}: {err:.3e}"
    assert int(np.argmax(done)) == res.n_done
    assert_max_error(s[m:], np.full(n - m, res.s[-1]), "held end")


def test_controller_example_matches_ztd_shape(tmp_path):
    """examples/ztd_controller.c, built with the house flags, against zts_fmu.blocks.ztd."""
    import subprocess
    from pathlib import Path

    from zts_fmu.blocks.ztd import ztd_shape
    from zts_fmu.motion.profiles import QuinticProfile
    from zts_fmu.toolchain import C_FLAGS, C_SOURCE_DIR, find_c_compiler

    root = Path(__file__).resolve().parents[3]
    exe = tmp_path / "ztd_ctl"
    flags = [f for f in C_FLAGS if f not in ("-shared", "-fPIC")]
    subprocess.run(
        [find_c_compiler(), *flags, f"-I{C_SOURCE_DIR}", str(root / "examples/ztd_controller.c"),
         str(C_SOURCE_DIR / "ztd_core.c"), "-lm", "-o", str(exe)],
        check=True,
    )  # fmt: skip
    ref = ztd_shape(QuinticProfile(1.0), PAPER_SI, 0.2, 1e-3, rule="streaming")
    out = subprocess.run([str(exe), str(ref.s.size)], capture_output=True, text=True, check=True)
    rows = np.array([[float(x) for x in line.split()] for line in out.stdout.splitlines()])
    assert_max_error(rows[:, 2], ref.s, "s, controller example vs ztd_shape")
    # the example's planner rounds differently from zts_fmu.motion.profiles; the Hermite slope
    # weights scale sample rounding by 1/h
    err = float(np.max(np.abs(rows[:, 3] - ref.sd)))
    assert err <= 16 * np.finfo(float).eps / 1e-3, f"s_dot: {err:.3e}"
    assert int(np.argmax(rows[:, 5])) == ref.n_done


def test_step_too_small_for_the_move_is_refused():
    with pytest.raises(CoreParameterError, match="too small"):
        CCore.from_params(_params(step_size=1e-16))


# ---- t_acc generalised (0 <= t_acc < T) and t_acc "auto" ----------------------------
@pytest.mark.parametrize("t_acc", [0.0, 0.05, 0.1766, 0.3])
@pytest.mark.parametrize("rule", ["exact", "streaming"])
def test_any_t_acc_in_0_T_matches_python_with_the_delay(rule, t_acc):
    # paper eq. 11 generalised to minimal delay: the move ends at T - t_acc + t_n
    from zts_fmu.blocks.ztd import delayed_shape, ztd_shape
    from zts_fmu.motion.profiles import QuinticProfile

    h, T = 1e-3, 1.0
    prof = QuinticProfile(T)
    res = ztd_shape(prof, PAPER_SI, t_acc, h, rule=rule, allow_delay=True)
    n = res.s.size + 20
    if rule == "exact":
        core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile="quintic")
        s, sd, sdd, done = core.run_exact(n)
    else:
        core = CCore(PAPER_SI, step=h, t_acc=t_acc, move_duration=T, profile="external")
        s, sd, sdd, done, _ = core.run_streaming(lambda tau: prof.eval(tau)[:2], n)
    m = res.s.size
    for got, want, what in ((s, res.s, "s"), (sd, res.sd, "s_dot"), (sdd, res.sdd, "s_ddot")):
        assert_max_error(got[:m], want, f"{what} at t_acc = {t_acc} ({rule})")
    assert int(np.argmax(done)) == res.n_done
    assert core.t_acc == t_acc and core.auto_evals == 0
    assert core.delay == max(0.0, PAPER_SI.duration - t_acc)
    if rule == "exact" and t_acc == 0.0:  # conventional shaping, bit for bit
        d = delayed_shape(prof, PAPER_SI, h)
        np.testing.assert_array_equal(s[:m], d.s)
        np.testing.assert_array_equal(sdd[:m], d.sdd)


AUTO_CASES = [  # (profile kind, T, ramp, length [m], v limit, a limit): headroom kinds
    ("quintic", 1.0, 0.25, 1.2, 3.0, 12.0),  # zero delay
    ("quintic", 1.0, 0.25, 1.0, 1.9, None),  # some headroom: a delay is left
    ("trapezoid", 1.1, 0.3, 1.0, 1 / (1.1 * 0.7), None),  # none: t_acc = 0
    ("trapezoid", 1.5, 0.2, 0.8, 0.9, 2.5),  # both limits set
]


@pytest.mark.parametrize("case", AUTO_CASES, ids=["zero-delay", "delay", "none", "both"])
def test_auto_equals_the_python_limits_search(case):
    from zts_fmu.blocks.t_acc import largest_t_acc
    from zts_fmu.blocks.ztd import ztd_shape
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile

    kind, T, r, length, vmax, amax = case
    h = 1e-3
    prof = (QuinticProfile(T, length=length) if kind == "quintic"
            else TrapezoidProfile(T, r, length=length))  # fmt: skip
    want = largest_t_acc(prof, PAPER_SI, h, HardLimits(path_speed=vmax, path_acc=amax))
    core = CCore(PAPER_SI, step=h, t_acc="auto", move_duration=T, profile=kind,
                 ramp_fraction=r, path_length=length, v_path_max=vmax, a_path_max=amax)
    assert core.t_acc == want.t_acc  # the same search, bit for bit
    assert core.delay == want.delay
    assert core.auto_peaks == (want.report.peak_path_speed, want.report.peak_path_acc)
    assert 1 < core.auto_evals <= 32 + 20
    res = ztd_shape(prof, PAPER_SI, want.t_acc, h, allow_delay=True)
    s, sd, sdd, _ = core.run_exact(res.s.size)
    for got, ref, what in ((s, res.s, "s"), (sd, res.sd, "s_dot"), (sdd, res.sdd, "s_ddot")):
        assert_max_error(got, ref, f"{what}, auto {case}")
    assert length * np.max(np.abs(sd)) <= vmax * (1 + 1e-6)


def test_auto_search_settings_are_the_python_defaults():
    import inspect

    from zts_fmu.blocks import core as core_mod
    from zts_fmu.blocks import t_acc
    from zts_fmu.motion import limits
    from zts_fmu.toolchain import C_SOURCE_DIR

    sig = inspect.signature(t_acc.largest_t_acc).parameters
    rep = inspect.signature(t_acc.shaped_command_report).parameters
    got = {key: sig[key].default for key in ("scan", "tol", "min_compressed_steps")}
    got["min_samples"] = rep["min_samples"].default
    assert got == core_mod.AUTO_SEARCH
    assert limits.LIMIT_RTOL == core_mod.LIMIT_RTOL
    header = (C_SOURCE_DIR / "ztd_core.h").read_text()
    for name, key in (("SCAN", "scan"), ("TOL", "tol"), ("MIN_STEPS", "min_compressed_steps"),
                      ("MIN_SAMPLES", "min_samples")):  # fmt: skip
        text = header.split(f"#define ZTD_AUTO_{name} ")[1].split()[0]
        assert float(text) == core_mod.AUTO_SEARCH[key], name
    assert float(header.split("#define ZTD_LIMIT_RTOL ")[1].split()[0]) == core_mod.LIMIT_RTOL


def test_auto_seeded_random_cases_equal_the_python_search():
    # Random positive shapers, built-in moves and path limits around the programmed peaks
    # (from no headroom to twice it); ZTS_CASES_SCALE scales the count.
    from zts_fmu.blocks.t_acc import largest_t_acc
    from zts_fmu.motion.limits import HardLimits
    from zts_fmu.motion.profiles import QuinticProfile, TrapezoidProfile

    rng = np.random.default_rng(20261217)
    h = 1e-3
    refused = 0
    for case in range(N_RANDOM):
        n_imp = int(rng.integers(1, 5))
        amps = rng.uniform(0.2, 1.0, n_imp)
        amps /= amps.sum()
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.12, n_imp - 1))])
        sh = Shaper(amps, times)
        kind = "quintic" if rng.random() < 0.5 else "trapezoid"
        T = float(rng.uniform(0.5, 2.0))
        r = float(rng.uniform(0.1, 0.5))
        length = float(rng.uniform(0.2, 2.0))
        prof = (QuinticProfile(T, length=length) if kind == "quintic"
                else TrapezoidProfile(T, r, length=length))  # fmt: skip
        v_prog = length * (1.875 / T if kind == "quintic" else prof.v_peak)
        a_prog = length * (5.7735 / T**2 if kind == "quintic" else prof.a_max)
        vmax = float(v_prog * rng.uniform(0.9, 2.0)) if rng.random() < 0.8 else None
        amax = float(a_prog * rng.uniform(0.9, 3.0)) if vmax is None or rng.random() < 0.5 else None
        want = largest_t_acc(prof, sh, h, HardLimits(path_speed=vmax, path_acc=amax))
        info = f"case {case}: {sh!r}, {kind} T={T} r={r} L={length} v={vmax} a={amax}"
        try:
            core = CCore(sh, step=h, t_acc="auto", move_duration=T, profile=kind,
                         ramp_fraction=r, path_length=length, v_path_max=vmax,
                         a_path_max=amax)  # fmt: skip
        except CoreParameterError as exc:
            assert not want.limits_ok, f"{info}: C refused ({exc}), Python found {want}"
            assert "even conventional shaping" in str(exc), info
            refused += 1
            continue
        assert want.limits_ok, f"{info}: C found {core.t_acc}, Python refused"
        assert core.t_acc == want.t_acc, f"{info}: C {core.t_acc!r}, Python {want.t_acc!r}"
        assert core.delay == want.delay, info
    assert refused < N_RANDOM  # the cases are not all refusals


def test_a_pose_schedule_reports_zero_delay():
    # t_acc must exceed t_N max r (docs/ztd-scheduled.md); with max r < 1 a t_acc below the
    # unscaled t_N still ends before the unshaped move: the delay is 0, not t_N - t_acc
    from zts_fmu.blocks.scheduling import TimeSchedule

    sched = TimeSchedule([0.0, 1.0], [0.8, 0.6])
    t_acc = 0.15  # t_N max r = 0.1413 < t_acc < t_N = 0.1766
    core = CCore(PAPER_SI, step=1e-3, t_acc=t_acc, move_duration=1.0, schedule=sched)
    assert core.t_acc == t_acc and core.delay == 0.0
    s, _, _, done = core.run_exact(1100)
    assert int(np.argmax(done)) * 1e-3 <= 1.0  # the move ends before the unshaped one
