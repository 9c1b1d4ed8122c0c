"""The Shaper value: validation, immutability, convolution (several modes), centroid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zts_fmu.errors import ZtsError
from zts_fmu.shaping.analysis import residual_vibration
from zts_fmu.shaping.design import zv, zvd
from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper, ShaperError


def test_paper_si_constants_form_a_valid_shaper():
    s = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES)
    assert s.n == 3
    assert s.duration == pytest.approx(0.1766, abs=1e-12)
    assert s.centroid == pytest.approx(0.4069 * 0.0891 + 0.2562 * 0.1766, abs=1e-12)


@pytest.mark.parametrize(
    ("amps", "times", "kwargs", "words"),
    [
        ([0.5, 0.5], [0.0], {}, "pair up"),
        ([], [], {}, "at least one"),
        ([0.5, float("nan")], [0.0, 0.1], {}, "finite"),
        ([0.5, 0.5], [0.0, float("inf")], {}, "finite"),
        ([0.5, 0.5], [0.01, 0.1], {}, "t_1"),
        ([0.5, 0.5], [0.0, 0.0], {}, "increase strictly"),
        ([0.3, 0.3, 0.4], [0.0, 0.2, 0.1], {}, "increase strictly"),
        ([0.5, 0.4], [0.0, 0.1], {}, "sum to"),
        ([1.5, -0.5], [0.0, 0.1], {}, "> 0"),
        ([1.0, 0.0], [0.0, 0.1], {}, "> 0"),
    ],
)
def test_bad_values_raise_shaper_error_naming_them(amps, times, kwargs, words):
    with pytest.raises(ShaperError, match=words) as info:
        Shaper(amps, times, **kwargs)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ZtsError)


def test_negative_impulses_only_when_allowed():
    s = Shaper([1.5, -1.0, 0.5], [0.0, 0.1, 0.2], allow_negative=True)
    assert s.amplitudes[1] == -1.0


def test_amplitude_sum_tolerance_is_1e_12():
    Shaper([0.5, 0.5 + 5e-13], [0.0, 0.1])
    with pytest.raises(ShaperError):
        Shaper([0.5, 0.5 + 5e-12], [0.0, 0.1])


def test_value_is_immutable():
    s = Shaper([0.5, 0.5], [0.0, 0.1])
    with pytest.raises(ValueError):
        s.amplitudes[0] = 0.9
    with pytest.raises(ValueError):
        s.times[1] = 0.2
    with pytest.raises(AttributeError):
        s.other = 1  # __slots__: no new attributes


def test_equality_and_hash_ignore_the_name():
    a = Shaper([0.5, 0.5], [0.0, 0.1], name="a")
    b = Shaper([0.5, 0.5], [0.0, 0.1], name="b")
    assert a == b and hash(a) == hash(b)
    assert a != Shaper([0.5, 0.5], [0.0, 0.2])


def test_convolution_multiplies_residual_vibration():
    # The product shaper's transform is the product of the two transforms, so V multiplies
    # exactly at every frequency and damping (paper eq. 7 factors over the double sum).
    a = zvd(4.5, 0.05)
    b = zv(11.0, 0.02)
    p = a * b
    f = np.linspace(0.5, 20.0, 301)
    for z in (0.0, 0.05, 0.2):
        np.testing.assert_allclose(
            residual_vibration(p, f, z),
            residual_vibration(a, f, z) * residual_vibration(b, f, z),
            rtol=1e-10,
            atol=1e-13,
        )
    assert p.n == a.n * b.n
    assert p.duration == pytest.approx(a.duration + b.duration, rel=1e-14)
    assert p.centroid == pytest.approx(a.centroid + b.centroid, rel=1e-12)
    assert math.fsum(p.amplitudes.tolist()) == pytest.approx(1.0, abs=1e-12)
    assert p.name == f"{a.name}*{b.name}"


def test_convolution_merges_coincident_impulses():
    # Two equal ZV shapers give impulses at 0, T/2 (twice) and T: three, as ZVD at zeta 0.
    a = zv(5.0, 0.0)
    p = a.convolve(a)
    assert p.n == 3
    np.testing.assert_allclose(p.amplitudes, [0.25, 0.5, 0.25], atol=1e-15)
    assert p == zvd(5.0, 0.0) or np.allclose(p.times, zvd(5.0, 0.0).times, atol=1e-15)


def test_to_dict_round_trips():
    s = zvd(4.5, 0.05)
    d = s.to_dict()
    assert d["kind"] == "zvd"
    assert Shaper(d["amplitudes"], d["times"]) == s
    assert d["duration"] == s.duration and d["centroid"] == s.centroid


def test_docstring_examples_of_the_design_modules():
    import doctest

    import zts_fmu.shaping.analysis
    import zts_fmu.shaping.design
    import zts_fmu.shaping.merge
    import zts_fmu.shaping.shaper

    modules = (
        zts_fmu.shaping.shaper,
        zts_fmu.shaping.analysis,
        zts_fmu.shaping.design,
        zts_fmu.shaping.merge,
    )
    for module in modules:
        result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.attempted > 0 and result.failed == 0, module.__name__
