"""Residual vibration (paper eq. 7), sensitivity, insensitivity, and discretisation onto a step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import PAPER_SI as PAPER
from support import cases

from zts_fmu.shaping.analysis import (
    discretise,
    discretised_worst_residual,
    insensitivity,
    residual_vibration,
    sensitivity_curve,
    sensitivity_surface,
    worst_residual,
)
from zts_fmu.shaping.design import ei_hump, si, zv, zvd
from zts_fmu.shaping.shaper import Shaper, ShaperError

EXAMPLES = cases(25)
BAND = (3.6, 5.4)  # paper IV-B


def eq7_literal(shaper: Shaper, f: float, zeta: float) -> float:
    """Paper eq. 6-7 term by term, scalar: the peer of the vectorised implementation."""
    w = 2 * math.pi * f
    wd = w * math.sqrt(1 - zeta * zeta)
    a = sum(
        ai * math.exp(w * zeta * ti) * math.cos(wd * ti)
        for ai, ti in zip(shaper.amplitudes, shaper.times, strict=True)
    )
    b = sum(
        ai * math.exp(w * zeta * ti) * math.sin(wd * ti)
        for ai, ti in zip(shaper.amplitudes, shaper.times, strict=True)
    )
    return math.exp(-w * zeta * shaper.duration) * math.sqrt(a * a + b * b)


def test_vectorised_matches_eq7_term_by_term():
    f = np.linspace(0.2, 15.0, 37)
    z = np.array([0.0, 0.03, 0.1, 0.5])
    v = residual_vibration(PAPER, f[None, :], z[:, None])
    assert v.shape == (4, 37)
    for i, zi in enumerate(z):
        for j, fj in enumerate(f):
            assert v[i, j] == pytest.approx(eq7_literal(PAPER, fj, zi), rel=1e-12, abs=1e-15)


def test_scalar_in_scalar_out_and_broadcasting():
    assert isinstance(residual_vibration(PAPER, 4.5, 0.05), float)
    assert residual_vibration(PAPER, np.ones(5), 0.05).shape == (5,)
    assert residual_vibration(PAPER, 4.5, np.zeros(3)).shape == (3,)


def test_single_impulse_and_zero_frequency_give_full_vibration():
    one = Shaper([1.0], [0.0])
    np.testing.assert_allclose(residual_vibration(one, np.linspace(0, 9, 10), 0.1), 1.0)
    # At f = 0 every term is A_i: V = sum A_i = 1 for any positive shaper.
    assert residual_vibration(PAPER, 0.0, 0.05) == pytest.approx(1.0, abs=1e-15)


def test_paper_si_worst_v_on_band_is_15_percent():
    assert worst_residual(PAPER, BAND, 0.05, num=1000) == pytest.approx(0.150, abs=5e-4)


@pytest.mark.parametrize(
    ("f", "zeta", "words"),
    [
        (-1.0, 0.0, "frequency"),
        (float("nan"), 0.0, "frequency"),
        (4.5, 1.0, "damping"),
        (4.5, -0.1, "damping"),
    ],
)
def test_bad_frequency_or_damping(f, zeta, words):
    with pytest.raises(ShaperError, match=words):
        residual_vibration(PAPER, f, zeta)


def test_sensitivity_curve_and_surface_sample_eq7():
    f, v = sensitivity_curve(PAPER, 1.0, 9.0, 0.05, num=101)
    assert f[0] == 1.0 and f[-1] == 9.0 and v.shape == (101,)
    np.testing.assert_allclose(v, residual_vibration(PAPER, f, 0.05), rtol=0, atol=0)
    f2, z2, s = sensitivity_surface(PAPER, (2.0, 7.0), (0.0, 0.2), num_f=50, num_zeta=11)
    assert s.shape == (11, 50)
    assert s[3, 7] == pytest.approx(eq7_literal(PAPER, f2[7], z2[3]), rel=1e-12)
    # paper Fig. 9: SI is flatter than ZV across the band, at every damping.
    zvs = zv(4.5, 0.05)
    _, _, s_zv = sensitivity_surface(zvs, BAND, (0.0, 0.2), num_f=50, num_zeta=11)
    _, _, s_si = sensitivity_surface(PAPER, BAND, (0.0, 0.2), num_f=50, num_zeta=11)
    assert np.all(s_si.max(axis=1) < s_zv.max(axis=1))
    with pytest.raises(ShaperError, match="range"):
        sensitivity_curve(PAPER, 5.0, 4.0)


def test_insensitivity_zv_closed_form():
    # ZV at zeta 0: V = |cos(pi f / (2 f0))|, so V <= Vt on a width 4 asin(Vt) / pi.
    for vt in (0.02, 0.05, 0.1):
        assert insensitivity(zv(4.0), vt, 4.0) == pytest.approx(
            4 * math.asin(vt) / math.pi, abs=1e-9
        )


@pytest.mark.parametrize(
    ("name", "shaper", "published"),
    [
        ("zvd", zvd(4.5), 0.29),
        ("ei", ei_hump(4.5, 0.0, 0.05, 1), 0.40),
        ("ei2", ei_hump(4.5, 0.0, 0.05, 2), 0.73),
        ("ei3", ei_hump(4.5, 0.0, 0.05, 3), 0.97),
    ],
)
def test_insensitivity_matches_published_i5(name, shaper, published):
    # Published I(5 %) at zeta 0 (Singhose et al.), quoted to two digits: +-0.01.
    assert insensitivity(shaper, 0.05, 4.5) == pytest.approx(published, abs=0.01)


def test_insensitivity_zero_when_design_point_is_outside_tolerance():
    assert insensitivity(zv(4.5), 0.05, 6.0) == 0.0


def test_rounding_vs_splitting_on_12_ms():
    # Anchors: rounding the paper's times to 12 ms gives 17.8 %, splitting keeps 15.2 %.
    assert discretised_worst_residual(PAPER, 0.012, BAND, 0.05, rule="round") == pytest.approx(
        0.178, abs=5e-4
    )
    assert discretised_worst_residual(PAPER, 0.012, BAND, 0.05, rule="split") == pytest.approx(
        0.152, abs=5e-4
    )


def test_split_keeps_gain_and_centroid_and_lands_on_grid():
    h = 0.012
    d = discretise(PAPER, h)
    assert math.fsum(d.amplitudes.tolist()) == pytest.approx(1.0, abs=1e-12)
    assert d.centroid == pytest.approx(PAPER.centroid, abs=1e-12)
    steps = d.times / h
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.all(d.amplitudes > 0)
    # 0.0891 = 7.425 h: 0.575 of A_2 at 7 h, 0.425 at 8 h.
    assert d.amplitudes[1] == pytest.approx(0.575 * 0.4069, abs=1e-12)


def test_on_grid_shaper_is_unchanged():
    s = Shaper([0.25, 0.5, 0.25], [0.0, 0.1, 0.2])
    d = discretise(s, 0.001)
    np.testing.assert_allclose(d.amplitudes, s.amplitudes, atol=1e-15)
    np.testing.assert_allclose(d.times, s.times, atol=1e-15)


@pytest.mark.parametrize(
    ("h", "rule", "words"),
    [(0.0, "split", "step"), (-1e-3, "split", "step"), (1e-3, "linear", "rule")],
)
def test_bad_discretisation(h, rule, words):
    with pytest.raises(ShaperError, match=words):
        discretise(PAPER, h, rule)


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    f=st.floats(0.5, 30.0),
    zeta=st.floats(0.0, 0.15),
    vtol=st.floats(0.07, 0.25),  # 3 impulses cannot hold 5 % on +-20 % at zeta 0
    steps_per_period=st.floats(20.0, 200.0),
)
def test_discretised_worst_v_within_001_for_fine_steps(f, zeta, vtol, steps_per_period):
    d = si(f, zeta, vtol)
    h = 1.0 / (steps_per_period * f)  # h <= 1 / (20 f)
    vd = discretised_worst_residual(d.shaper, h, d.band, zeta)
    vc = worst_residual(d.shaper, d.band, zeta)
    assert abs(vd - vc) <= 0.01, (f, zeta, vtol, h, vd, vc)


@settings(max_examples=EXAMPLES, deadline=None)
@given(f=st.floats(0.1, 50.0), zeta=st.floats(0.0, 0.9))
def test_residual_vibration_nonnegative_and_bounded(f, zeta):
    v = residual_vibration(PAPER, np.array([0.5, 1.0, 2.0]) * f, zeta)
    # |sum A_i e_i p_i| <= sum A_i = 1 for positive amplitudes (each decay factor <= 1).
    assert np.all(v >= 0.0) and np.all(v <= 1.0 + 1e-12)
