"""Shaper design: closed forms, EI family, SI by paper eq. 9, the one entry point, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import approx_fprime
from support import cases

from zts_fmu.shaping.analysis import insensitivity, residual_vibration, worst_residual
from zts_fmu.shaping.design import (
    Design,
    design,
    ei,
    ei_hump,
    resolve_band,
    si,
    zv,
    zv_dk,
    zvd,
    zvdd,
)
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper, ShaperError
from zts_fmu.shaping.si import _v2_grad

EXAMPLES = cases(25)
F0, Z0, BAND = 4.5, 0.05, (3.6, 5.4)  # paper IV-B


def damped_period(f, z):
    return 1.0 / (f * math.sqrt(1 - z * z))


# ------------------------------------------------------------------ ZV family


def test_zv_undamped_closed_form():
    s = zv(4.0, 0.0)
    np.testing.assert_allclose(s.amplitudes, [0.5, 0.5], atol=1e-15)
    assert s.times[1] == pytest.approx(0.125, abs=1e-15)  # half the period of 4 Hz


@pytest.mark.parametrize("z", [0.0, 0.05, 0.3])
def test_zv_and_zvd_published_formulas(z):
    k = math.exp(-z * math.pi / math.sqrt(1 - z * z))
    td = damped_period(F0, z)
    s = zv(F0, z)
    np.testing.assert_allclose(s.amplitudes, [1 / (1 + k), k / (1 + k)], rtol=1e-14)
    np.testing.assert_allclose(s.times, [0, td / 2], rtol=1e-14)
    s = zvd(F0, z)
    d = (1 + k) ** 2
    np.testing.assert_allclose(s.amplitudes, [1 / d, 2 * k / d, k * k / d], rtol=1e-14)
    np.testing.assert_allclose(s.times, [0, td / 2, td], rtol=1e-14)


@pytest.mark.parametrize("z", [0.0, 0.05, 0.3])
def test_zv_zvd_zvdd_vanish_at_the_design_point(z):
    for s in (zv(F0, z), zvd(F0, z), zvdd(F0, z), zv_dk(F0, z, 4)):
        assert residual_vibration(s, F0, z) == pytest.approx(0.0, abs=1e-13)
    # Away from the zero ZV's V grows linearly, ZVD's quadratically (zero derivative):
    # doubling the frequency error doubles V for ZV and quadruples it for ZVD.
    for s, ratio in ((zv(F0, z), 2.0), (zvd(F0, z), 4.0)):
        v1, v2 = (residual_vibration(s, F0 * (1 + e), z) for e in (1e-3, 2e-3))
        assert v2 / v1 == pytest.approx(ratio, rel=5e-3)


def test_zv_dk_general_is_repeated_zv():
    # ZV-D^k = ZV convolved k + 1 times with itself (Singer and Seering).
    base = zv(F0, Z0)
    s = base
    for k in range(1, 4):
        s = s * base
        np.testing.assert_allclose(zv_dk(F0, Z0, k).amplitudes, s.amplitudes, rtol=1e-12)
        np.testing.assert_allclose(zv_dk(F0, Z0, k).times, s.times, rtol=1e-12)
    assert zv_dk(F0, Z0, 2) == zvdd(F0, Z0)


@pytest.mark.parametrize(
    ("kind", "duration", "max_v"),
    [("zv", 0.1113, 0.290), ("zvd", 0.2225, 0.084), ("zvdd", 0.3338, 0.024)],
)
def test_zv_family_figures_on_the_paper_band(kind, duration, max_v):
    d = design(kind, freq=F0, zeta=Z0)
    assert d.band == pytest.approx(BAND)
    assert d.shaper.duration == pytest.approx(duration, abs=1e-4)
    assert d.worst_residual == pytest.approx(max_v, abs=1e-3)


# ------------------------------------------------------------------ EI family


def test_ei_undamped_published_formula():
    v = 0.05
    s = ei(2.0, 0.0, v)
    np.testing.assert_allclose(s.amplitudes, [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4], rtol=1e-14)
    np.testing.assert_allclose(s.times, [0.0, 0.25, 0.5], rtol=1e-14)


def test_ei_damped_against_published_curve_fit():
    # Singhose, Seering, Singer (1997) fits for 0 <= zeta <= 0.3, 0 <= V <= 0.15; the fit
    # holds t_3 = T_d, the exact shaper solved here is up to 0.8 % of T_d shorter.
    for v, z in ((0.05, 0.05), (0.1, 0.1), (0.05, 0.15)):
        a1 = 0.24968 + 0.24961 * v + 0.80008 * z + 1.23328 * v * z + 0.49599 * z**2
        a1 += 3.17316 * v * z**2
        a3 = 0.25149 + 0.21474 * v - 0.83249 * z + 1.41498 * v * z + 0.85181 * z**2
        a3 -= 4.90094 * v * z**2
        t2 = 0.49990 + 0.46159 * v * z + 4.26169 * v * z**2 + 1.75601 * v * z**3
        t2 += 8.57843 * v**2 * z - 108.644 * v**2 * z**2 + 336.989 * v**2 * z**3
        td = damped_period(F0, z)
        s = ei(F0, z, v)
        np.testing.assert_allclose(s.amplitudes, [a1, 1 - a1 - a3, a3], atol=2e-3)
        assert s.times[1] / td == pytest.approx(t2, abs=5e-3)
        assert s.duration / td == pytest.approx(1.0, abs=1e-2)


@pytest.mark.parametrize("humps", [1, 2, 3])
@pytest.mark.parametrize("z", [0.0, 0.05, 0.15])
def test_ei_humps_reach_vtol_with_zero_slope_and_zeros_between(humps, z):
    v = 0.05
    s = ei_hump(F0, z, v, humps)
    assert s.n == humps + 2
    f = np.linspace(0.3 * F0, 1.7 * F0, 40001)
    vv = residual_vibration(s, f, z)
    inner = slice(np.argmax(vv < v), len(vv) - np.argmax(vv[::-1] < v))
    core = vv[inner]
    peaks = np.flatnonzero((core[1:-1] > core[:-2]) & (core[1:-1] > core[2:])) + 1
    dips = np.flatnonzero((core[1:-1] < core[:-2]) & (core[1:-1] < core[2:])) + 1
    assert len(peaks) == humps and len(dips) == humps + 1
    np.testing.assert_allclose(core[peaks], v, atol=1e-6)
    np.testing.assert_allclose(core[dips], 0.0, atol=2e-3)  # grid resolution of a V zero


@pytest.mark.parametrize(("kind", "duration"), [("ei", 0.2225), ("ei2", 0.3320), ("ei3", 0.4417)])
def test_ei_family_figures_on_the_paper_band(kind, duration):
    d = design(kind, freq=F0, zeta=Z0)
    assert d.vtol == 0.05
    # Field figures are to 4 digits from a curve-fit design; the exact one is <= 0.7 ms off.
    assert d.shaper.duration == pytest.approx(duration, abs=1e-3)
    assert d.worst_residual == pytest.approx(0.050, abs=5e-4)


@pytest.mark.parametrize("humps", [1, 2, 3])
def test_ei_scales_with_frequency(humps):
    # V depends on w t only: the design at f is the design at 1 Hz with times over f.
    for z in (0.1, 0.25):
        ref = ei_hump(1.0, z, 0.05, humps)
        s = ei_hump(7.3, z, 0.05, humps)
        np.testing.assert_allclose(s.times * 7.3, ref.times, atol=1e-10)
        np.testing.assert_allclose(s.amplitudes, ref.amplitudes, atol=1e-10)


def test_ei_branch_end_is_reported():
    with pytest.raises(ShaperError, match="no solution beyond zeta"):
        ei_hump(4.5, 0.35, 0.05, 3)


def test_ei_insensitivity_grows_with_humps():
    widths = [insensitivity(ei_hump(F0, 0.0, 0.05, h), 0.05, F0) for h in (1, 2, 3)]
    assert widths[0] < widths[1] < widths[2]


# ------------------------------------------------------------------ SI (paper eq. 9)


def test_gradient_of_v2_matches_finite_differences():
    rng = np.random.default_rng(7)
    n = 4
    w = 2 * math.pi * rng.uniform(3, 6, 9)
    z = rng.uniform(0, 0.2, 9)
    a = rng.uniform(0.1, 1, n)
    x = np.concatenate((a / a.sum(), np.cumsum(rng.uniform(0.02, 0.1, n - 1))))
    _, g = _v2_grad(x, n, w, z)
    for j in range(w.size):
        fd = approx_fprime(x, lambda xx, j=j: _v2_grad(xx, n, w, z)[0][j], 1e-7)
        np.testing.assert_allclose(g[j], fd, rtol=1e-4, atol=1e-6)


def test_paper_si_design():
    d = si(F0, Z0, 0.15, band=BAND, impulses=3)
    np.testing.assert_allclose(d.shaper.times, PAPER_SI_TIMES, atol=5e-4)
    np.testing.assert_allclose(d.shaper.amplitudes, PAPER_SI_AMPLITUDES, atol=2e-3)
    assert d.verify_points >= 1000 and d.verify_points >= 10 * d.samples
    assert d.worst_residual <= 0.1505
    assert worst_residual(d.shaper, BAND, Z0, num=1000) <= 0.1505
    # the default of the entry point is the paper's case
    assert design("si").shaper.times == pytest.approx(d.shaper.times, abs=1e-9)


def test_no_shorter_three_impulse_shaper_exists():
    # Global check of the local optimiser: for fixed times, eq. 9 is convex in A (|sum A_i
    # p_i| <= V0). Replacing each disc by the circumscribed 32-gon makes it a linear
    # programme whose feasible set contains the true one; if that LP is infeasible for
    # every t_2 on a fine grid, no 3-impulse shaper with that t_3 meets eq. 9.
    from scipy.optimize import linprog

    d = si(F0, Z0, 0.15, band=BAND)
    w = 2 * math.pi * np.linspace(*BAND, d.samples)
    wd = w * math.sqrt(1 - Z0**2)
    theta = np.linspace(0, 2 * math.pi, 32, endpoint=False)

    def relaxed_feasible(t2, t3):
        t = np.array([0.0, t2, t3])
        e = np.exp(-w[:, None] * Z0 * (t3 - t))
        ph = wd[:, None] * t
        rows = (e[:, None, :] * np.cos(ph[:, None, :] - theta[None, :, None])).reshape(-1, 3)
        r = linprog(
            np.zeros(3),
            A_ub=rows,
            b_ub=np.full(len(rows), 0.15),
            A_eq=np.ones((1, 3)),
            b_eq=[1.0],
            bounds=[(0, None)] * 3,
            method="highs",
        )
        return r.status == 0

    assert relaxed_feasible(d.shaper.times[1], d.shaper.times[2])  # the LP sees feasibility
    for shorter in (0.002, 0.01, 0.04):
        t3 = d.shaper.duration - shorter
        grid = np.linspace(0.002, t3 - 0.002, 100)
        assert not any(relaxed_feasible(t2, t3) for t2 in grid), shorter


def test_si_with_and_without_gradients_agree():
    a = si(F0, Z0, 0.15, band=BAND)
    b = si(F0, Z0, 0.15, band=BAND, use_gradients=False)
    np.testing.assert_allclose(b.shaper.times, a.shaper.times, atol=2e-5)
    np.testing.assert_allclose(b.shaper.amplitudes, a.shaper.amplitudes, atol=2e-4)


def test_si_is_no_longer_than_ei_on_eis_own_band():
    # EI (5 %) is a feasible point of eq. 9 on its own I(5 %) band, so the minimum-duration
    # SI there cannot be longer.
    e = ei(F0, 0.0, 0.05)
    width = insensitivity(e, 0.05, F0)
    d = si(F0, 0.0, 0.05, fraction=0.98 * width / 2)
    assert d.shaper.duration <= e.duration + 1e-9
    assert d.worst_residual <= 0.05 + 1e-3


def test_si_free_impulses_5_percent_figure():
    # Field figure: V <= 5 % on 3.6-5.4 Hz with free impulse count: 0.2185 s.
    d = si(F0, Z0, 0.05, band=BAND, impulses=4)
    assert d.shaper.duration == pytest.approx(0.2185, abs=5e-4)
    assert d.worst_residual <= 0.05 + 1e-3


# Wide bands (a robot's modes spread over its poses). Bounds: the shortest t_n of 100
# seeded random SLSQP starts (numpy default_rng(12345), amplitudes on the simplex, times up
# to n periods of the band's middle, each refined against a 1000-point grid), 0.74 s for
# 1-10 Hz being the figure the structured starts alone once missed (reported infeasible).
WIDE_CASES = [
    # (band [Hz], impulses, zeta, V0, multi-start best t_n [s])
    ((1.0, 10.0), 8, 0.05, 0.15, 0.73894),
    ((2.0, 8.0), 4, 0.1, 0.15, 0.52190),
    ((3.0, 6.0), 3, 0.05, 0.15, 0.21265),
]


@pytest.mark.parametrize(("band", "n", "zeta", "v0", "reference"), WIDE_CASES)
def test_si_wide_band_is_feasible_and_as_short_as_multistart(band, n, zeta, v0, reference):
    d = si(vtol=v0, zeta=zeta, band=band, impulses=n)
    assert d.shaper.n == n
    assert np.all(d.shaper.amplitudes > 0) and np.all(np.diff(d.shaper.times) > 0)
    fd = np.linspace(*band, 20 * d.samples)
    assert residual_vibration(d.shaper, fd, zeta).max() <= v0 + 1e-3
    assert worst_residual(d.shaper, band, zeta, num=2000) <= v0 + 1e-3
    assert d.shaper.duration <= reference + 1e-4


def test_si_structured_starts_alone_miss_the_wide_band_optimum():
    # 2-8 Hz, 4 impulses: no structured start reaches a feasible point, so the optimum
    # above comes from the wider search; limited to them the report is an honest one.
    with pytest.raises(ShaperError, match="from 4 structured ZV-D/EI starts;"):
        si(vtol=0.15, zeta=0.1, band=(2.0, 8.0), impulses=4, starts=4)


def test_si_truly_infeasible_wide_spec_says_what_was_tried():
    # Two impulses, zeta = 0: V = |1 - a + a exp(j w t_2)|. V <= 0.01 at one w needs
    # |1 - 2a| <= 0.01 and w t_2 within 0.03 rad of an odd multiple of pi; over +-40 %
    # w t_2 spans (1.4 - 0.6) w0 t_2, more than 0.06 rad unless t_2 < 0.06 / (0.8 w0),
    # where w t_2 < pi. So no 2-impulse shaper of any duration meets it.
    with pytest.raises(ShaperError, match="infeasible") as err:
        si(4.5, 0.0, 0.01, fraction=0.4, impulses=2)
    msg = str(err.value)
    assert "random starts" in msg and "continuation" in msg and "more impulses" in msg


def test_si_damping_range_holds_its_worst_case():
    nominal = si(F0, Z0, 0.15, band=BAND)
    ranged = si(F0, vtol=0.15, band=BAND, zeta_range=(0.0, 0.2))
    assert ranged.zeta == (0.0, 0.2)
    assert worst_residual(nominal.shaper, BAND, (0.0, 0.2), num=500) > 0.155
    assert worst_residual(ranged.shaper, BAND, (0.0, 0.2), num=1000, num_zeta=41) <= 0.151
    assert ranged.shaper.duration >= nominal.shaper.duration - 1e-9


def test_si_duration_shrinks_as_tolerance_grows():
    durations = [si(F0, Z0, v, band=BAND).shaper.duration for v in (0.08, 0.15, 0.25)]
    assert durations[0] > durations[1] > durations[2]


def test_band_from_centre_and_fraction():
    assert resolve_band(4.5) == pytest.approx((3.6, 5.4, 4.5))
    assert resolve_band(10.0, fraction=0.1) == pytest.approx((9.0, 11.0, 10.0))
    assert resolve_band(None, (2.0, 4.0)) == (2.0, 4.0, 3.0)
    a = si(F0, Z0, 0.15, fraction=0.2)
    b = si(F0, Z0, 0.15, band=BAND)
    np.testing.assert_allclose(a.shaper.times, b.shaper.times, atol=1e-9)


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    f=st.floats(0.5, 30.0),
    zeta=st.floats(0.0, 0.15),
    vtol=st.floats(0.07, 0.3),
    fraction=st.floats(0.05, 0.2),
)
def test_si_properties(f, zeta, vtol, fraction):
    d = si(f, zeta, vtol, fraction=fraction)
    a = d.shaper.amplitudes
    assert math.fsum(a.tolist()) == pytest.approx(1.0, abs=1e-12)
    assert np.all(a > 0) and np.all(np.diff(d.shaper.times) > 0)
    fd = np.linspace(*d.band, 10 * d.samples)
    v = residual_vibration(d.shaper, fd, zeta)
    assert np.all(v >= 0)
    assert v.max() <= vtol + 1e-3
    assert d.worst_residual <= vtol + 1e-3


# ------------------------------------------------------------------ entry point, bad input


def test_design_returns_design_with_spec():
    d = design("ei", freq=10.0, zeta=0.02, vtol=0.1, band=(8.0, 12.0))
    assert isinstance(d, Design)
    assert d.kind == "ei" and d.band == (8.0, 12.0) and d.zeta == (0.02, 0.02)
    j = d.to_dict()
    assert j["kind"] == "ei" and j["zeta"] == 0.02 and j["band"] == [8.0, 12.0]
    assert j["worst_residual"] == d.worst_residual


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: zv(-1.0), "frequency"),
        (lambda: zvd(0.0), "frequency"),
        (lambda: si(float("inf")), "frequency"),
        (lambda: zv(4.5, 1.0), "damping"),
        (lambda: ei(4.5, -0.01), "damping"),
        (lambda: si(4.5, vtol=0.1, zeta_range=(0.2, 0.1)), "inverted"),
        (lambda: si(band=(5.4, 3.6)), "inverted"),
        (lambda: si(4.5, band=(3.6, 3.6)), "inverted"),
        (lambda: si(4.5, vtol=0.0), "V0"),
        (lambda: si(4.5, vtol=1.0), "V0"),
        (lambda: ei(4.5, 0.05, 1.2), "V0"),
        (lambda: si(4.5, impulses=1), "n >= 2"),
        (lambda: si(4.5, samples=1), "m >= 2"),
        (lambda: si(4.5, verify_points=100), "dense grid"),
        (lambda: si(4.5, 0.05, 0.001, impulses=2), "infeasible"),
        (lambda: si(4.5, 0.0, 0.01, band=(2.0, 8.0)), "infeasible"),
        (lambda: design("zz"), "kind"),
        (lambda: design("zvd", impulses=4), "si only"),
        (lambda: design("ei", samples=50), "si only"),
        (lambda: ei_hump(4.5, 0.0, 0.05, 4), "humps"),
        (lambda: zv_dk(4.5, 0.0, -1), "k"),
    ],
)
def test_bad_input_raises_shaper_error(call, words):
    with pytest.raises(ShaperError, match=words):
        call()


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    kind=st.sampled_from(["zv", "zvd", "zvdd", "ei", "ei2", "ei3"]),
    f=st.floats(0.2, 100.0),
    zeta=st.floats(0.0, 0.2),
    vtol=st.floats(0.01, 0.15),
)
def test_closed_form_and_ei_properties(kind, f, zeta, vtol):
    try:
        d = design(kind, freq=f, zeta=zeta, vtol=vtol if kind.startswith("ei") else None)
    except ShaperError as exc:
        # The exact multi-hump EI branch ends before zeta = 0.2 for the larger tolerances
        # (3 humps at V0 = 0.15: zeta 0.160; 2 humps: beyond 0.24), a documented error;
        # below zeta = 0.15 every kind must design.
        assert kind in ("ei2", "ei3") and zeta > 0.15, exc
        assert "no solution beyond zeta" in str(exc)
        return
    s = d.shaper
    assert math.fsum(s.amplitudes.tolist()) == pytest.approx(1.0, abs=1e-12)
    assert np.all(s.amplitudes > 0)
    v = residual_vibration(s, np.linspace(0.1 * f, 3 * f, 200), zeta)
    assert np.all(v >= 0) and np.all(v <= 1 + 1e-12)
    if kind.startswith("zv"):
        assert residual_vibration(s, f, zeta) <= 1e-10  # zero at the design point
    else:
        # Between its outer zeros an EI shaper's V peaks at vtol exactly (its humps).
        fg = np.linspace(0.3 * f, 1.7 * f, 8001)
        vg = residual_vibration(s, fg, zeta)
        dips = np.flatnonzero((vg[1:-1] < vg[:-2]) & (vg[1:-1] < vg[2:])) + 1
        inner = vg[dips[0] : dips[-1] + 1]
        assert inner.max() == pytest.approx(vtol, abs=1e-6)


# ---- near-duplicate impulses merged
def test_merge_close_impulses_of_a_product_for_nearby_modes():
    from zts_fmu.shaping.analysis import residual_vibration
    from zts_fmu.shaping.design import merge_close_impulses, zv

    prod = zv(2.56, 0.1) * zv(2.6, 0.1)  # 4 impulses, two of them 3 ms apart
    assert prod.n == 4
    gaps = np.diff(prod.times)
    merged = merge_close_impulses(prod, 0.005)
    assert merged.n == 3
    assert math.fsum(merged.amplitudes.tolist()) == pytest.approx(1.0, abs=1e-15)
    assert np.all(merged.amplitudes > 0)
    # the group at t_1 = 0 is alone, so the centroid is kept exactly
    assert merged.centroid == pytest.approx(prod.centroid, abs=1e-15)
    # moving amplitude A by d changes V by at most about A w d (paper eq. 5-6)
    a_moved = float(prod.amplitudes[1:3].min())
    d = float(gaps[1])
    for f in (2.56, 2.6):
        bound = a_moved * 2 * math.pi * f * d
        dv = abs(residual_vibration(merged, f, 0.1) - residual_vibration(prod, f, 0.1))
        assert dv <= bound
    assert merge_close_impulses(prod, 0.0) is prod
    assert merge_close_impulses(prod, float(gaps.min()) * 0.5) is prod


def test_merge_groups_are_anchored_at_their_first_impulse():
    from zts_fmu.shaping.design import merge_close_impulses

    s = Shaper([0.25] * 4, [0.0, 0.001, 0.002, 0.003])
    m = merge_close_impulses(s, 0.0015)
    assert m.amplitudes.tolist() == [0.5, 0.5]
    assert m.times.tolist() == pytest.approx([0.0, 0.0025], abs=1e-15)
    with pytest.raises(ShaperError, match=r"min_gap = -1 s: it must be finite and >= 0"):
        merge_close_impulses(s, -1)


def test_si_design_has_no_near_duplicate_impulses():
    from zts_fmu.shaping.design import SI_MERGE_GAP_PERIODS

    d = design("si", freq=4.5, zeta=0.05, impulses=5)
    td = 1.0 / (4.5 * math.sqrt(1 - 0.05**2))
    assert np.min(np.diff(d.shaper.times)) > SI_MERGE_GAP_PERIODS * td
    assert d.info["merged_impulses"] == 5 - d.shaper.n
