"""Settle-optimal shaper by linear programs: exact on a linear plant, where superposition is."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from zts_fmu.errors import ShaperError
from zts_fmu.motion.profiles import TrapezoidProfile
from zts_fmu.shaping.design import zv
from zts_fmu.shaping.settle_design import (
    polish_settle,
    predicted_error,
    settle_index,
    settle_optimal,
)
from zts_fmu.shaping.shaper import Shaper

H = 1e-3
F_D, ZETA = 2.5, 0.05  # damped frequency on the 2 ms grid: ZV's second impulse at 0.2 s
W0 = 2 * math.pi * F_D / math.sqrt(1 - ZETA**2)
T = np.arange(0, 4001) * H
PROFILE = TrapezoidProfile(0.6, 0.25)
_SYS = signal.cont2discrete(
    (
        np.array([[0.0, 1.0], [-(W0**2), -2 * ZETA * W0]]),
        np.array([[0.0], [W0**2]]),
        np.array([[1.0, 0.0]]),
        np.array([[0.0]]),
    ),
    H,
    method="zoh",
)


def _response(shaper: Shaper) -> np.ndarray:
    """The oscillator's output (N, 1) to the shaped command sum A_i s(t - t_i)."""
    u = np.zeros(T.size)
    for a, t_i in zip(shaper.amplitudes, shaper.times, strict=True):
        u += a * PROFILE.evaluate(T - round(t_i / H) * H)[0]
    _, y, _ = signal.dlsim(_SYS[:4] + (H,), u, t=T)
    return y.reshape(-1, 1)


UNSHAPED = _response(Shaper([1.0], [0.0]))
END = np.array([1.0])


def test_prediction_is_exact_superposition_on_a_linear_plant():
    s = Shaper([0.3, 0.45, 0.25], [0.0, 0.124, 0.31])
    np.testing.assert_allclose(predicted_error(T, UNSHAPED, END, s), _response(s) - END, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("band", [1e-2, 1e-3])
def test_settle_optimal_beats_zv_and_holds_in_simulation(band):
    d = settle_optimal(T, UNSHAPED, END, band)
    sh = d.shaper
    assert np.all(sh.amplitudes > 0) and math.fsum(sh.amplitudes.tolist()) == pytest.approx(1.0)
    assert sh.times[0] == 0.0 and sh.duration <= 0.45 + 1e-12
    assert d.band_m == band and sh.name == f"settle {band * 1e3:g} mm"
    # the simulation settles exactly where the prediction says (superposition is exact)
    err = _response(sh) - END
    i = settle_index(err, band)
    assert T[i] == d.settle_s
    assert np.max(np.abs(err[i:])) < band
    assert d.margin_m == pytest.approx(band - np.max(np.abs(err[i:])), abs=1e-12)
    # ZV at the mode is one positive shaper on the grid: the optimum is no later
    zv_shaper = zv(W0 / (2 * math.pi), ZETA)
    assert zv_shaper.times[1] == pytest.approx(0.2, abs=1e-12)
    t_zv = T[settle_index(_response(zv_shaper) - END, band)]
    assert d.settle_s <= t_zv
    un = d.unshaped_settle_s  # None: still outside at the record's end
    assert d.settle_s < (math.inf if un is None else un)


@pytest.mark.slow
def test_polish_keeps_an_exact_model():
    best, steps = polish_settle(T, UNSHAPED, END, 1e-2, _response, rounds=1)
    assert steps[0].max_model_error_m < 1e-12
    assert best.simulated_settle_s == steps[0].design.settle_s


def test_bad_settle_input_names_the_value():
    with pytest.raises(ShaperError, match=r"band_m = -1: it must be a finite number > 0"):
        settle_optimal(T, UNSHAPED, END, -1)
    with pytest.raises(ShaperError, match="too short"):
        settle_optimal(T[:300], UNSHAPED[:300], END, 1e-3)


@pytest.mark.slow
def test_zts_design_settle_from_a_trace_file(capsys, tmp_path):
    import csv
    import json

    from cosim.cli import main

    path = tmp_path / "unshaped.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x", "y", "z"])
        for k in range(T.size):
            w.writerow([repr(float(T[k])), repr(float(UNSHAPED[k, 0])), "0", "0"])
    argv = ["design", "settle", "--trace", str(path), "--target", "1", "0", "0"]
    assert main([*argv, "--band-mm", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    p3 = np.column_stack([UNSHAPED[:, 0], np.zeros(T.size), np.zeros(T.size)])
    direct = settle_optimal(T, p3, [1.0, 0.0, 0.0], 1e-2)
    assert out["predicted_settle_s"] == direct.settle_s
    assert out["times"] == direct.shaper.times.tolist()
    assert out["band_m"] == 1e-2 and out["trace"] == str(path)


@pytest.mark.parametrize(
    "argv, word",
    [
        (["settle", "--freq", "3"], "--freq applies to the shaper kinds, not settle"),
        (["zv", "--band-mm", "1"], "--band-mm applies to settle, not zv"),
        (["settle", "--band-mm", "-1"], "--band-mm -1.0: it must be a finite number > 0"),
        (["settle", "--trace", "x.csv", "--polish", "1"], "--polish co-simulates a --scenario"),
        (["settle", "--target", "1", "0", "0"], "--target applies to --trace"),
        (["settle", "--trace", "x.csv", "--from-modes"], "--from-modes identifies a --scenario"),
        (["zv", "--from-modes"], "--from-modes applies to settle, not zv"),
        (["settle", "--trace", "/no/such.csv"], "--trace '/no/such.csv'"),
    ],
)
def test_zts_design_settle_bad_options_exit_2_with_one_line(capsys, argv, word):
    from cosim.cli import main

    assert main(["design", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and word in captured.err, captured.err


def test_modal_trace_recovers_a_base_excited_mode():
    from zts_fmu.shaping.settle_design import modal_trace

    g, f, z = 0.3, 2.5, 0.1
    w = 2 * math.pi * f
    # truth: r'' + 2 z w r' + w^2 r = -a(t), exact for the piecewise-constant acceleration
    # of the trapezoid held over each step (ZOH), a taken at the step's middle
    a_mid = PROFILE.evaluate(T + H / 2)[2]
    dsys = signal.cont2discrete(
        (
            np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]),
            np.array([[0.0], [-1.0]]),
            np.array([[1.0, 0.0]]),
            np.array([[0.0]]),
        ),
        H,
        method="zoh",
    )
    _, r, _ = signal.dlsim(dsys[:4] + (H,), a_mid, t=T)
    s = PROFILE.evaluate(T)[0]
    p_cmd = s[:, None]
    p_meas = p_cmd + g * r
    m = modal_trace(T, p_cmd, p_meas, END, PROFILE.duration, [(f, z)])
    assert m.gains[0, 0] == pytest.approx(g, rel=0.01)
    vib = float(np.max(np.abs(g * r)))
    assert np.max(np.abs(m.p - p_meas)) < 0.01 * vib
    assert m.fit_rms_m < 0.01 * vib
    with pytest.raises(ShaperError, match=r"mode \(-1.0 Hz"):
        modal_trace(T, p_cmd, p_meas, END, PROFILE.duration, [(-1.0, 0.1)])


@pytest.mark.slow
def test_zts_design_settle_from_identified_modes(capsys):
    import json

    from cosim.cli import main

    assert main(["design", "settle", "--from-modes", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tcp"] == "modal model from the measured trace" and out["modes"]
    # the default plant's modes that show at the TCP lie near its lowest closed-loop mode
    assert all(2.0 < m["freq_hz"] < 3.0 for m in out["modes"])
    assert out["modal_fit_rms_m"] < 1e-3  # the model holds the measured ring
    assert out["predicted_settle_s"] < out["unshaped_settle_s"]
