"""Run figures: what each states (units, per-axis settling, each variant's t_acc), PNGs."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cosim.experiment.scenario import load_scenario
from cosim.experiment.setup import build_setup
from cosim.output.figures import run as plots
from cosim.runner import T_ACC_MARGIN_S


@pytest.fixture(scope="module")
def setup():
    # a fixed t_acc (the default "auto" is found per run and reported in the metrics)
    return build_setup(load_scenario().replace({"scenario.duration": 3.0, "ztd.t_acc": 0.2}))


def synthetic_run(setup, name, *, y_until_s, z_mm, shaper_duration=None):
    """y is 3 mm off its end value until y_until_s then 0.5 mm; z is z_mm off throughout."""
    h = setup.h
    t = np.arange(int(round(3.0 / h)) + 1) * h
    end = np.asarray(setup.path.positions([1.0])[0])
    p = np.tile(end, (t.size, 1))
    p[:, 1] += np.where(t < y_until_s, 3e-3, 0.5e-3)
    p[:, 2] += z_mm * 1e-3
    sd = np.where(t < 1.5, 1.0 / 1.5, 0.0)
    shaper = None if shaper_duration is None else {"duration": shaper_duration}
    return SimpleNamespace(
        name=name, t=t, p_meas=p, p_cmd=p, sd=sd, shaper=shaper,
        metrics={"move_end_s": 1.5, "settle_s": 2.7},  # a 3D settle time the plots must not quote
    )  # fmt: skip


@pytest.fixture
def figures(monkeypatch):
    """Keep the figures write_figures closes, to read their texts."""
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    return kept


def legend_texts(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]


@pytest.mark.slow
def test_figures_state_units_per_axis_settling_and_each_t_acc(setup, figures, tmp_path):
    runs = {
        "unshaped": synthetic_run(setup, "unshaped", y_until_s=2.2, z_mm=0.2),
        "ztd": synthetic_run(setup, "ztd", y_until_s=1.9, z_mm=-0.4),
        # an identified shaper longer than the scenario's t_acc: t_acc = t_n + margin
        "ztd_identified": synthetic_run(
            setup, "ztd_identified", y_until_s=1.8, z_mm=2.0, shaper_duration=0.3
        ),
    }
    written = plots.write_figures(str(tmp_path), setup, runs)
    assert written == list(plots.FIGURES)
    for name in written:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    by_name = dict(zip(written, figures, strict=True))

    fig3 = legend_texts(by_name["fig03_arc_velocity.png"])
    t_id = 0.3 + T_ACC_MARGIN_S
    assert f"ztd (t_acc = {setup.t_acc:.3g} s), ends 1.500 s" in fig3
    assert f"ztd_identified (t_acc = {t_id:.3g} s), ends 1.500 s" in fig3
    ax3 = by_name["fig03_arc_velocity.png"].axes[0]
    assert ax3.get_ylabel() == "commanded path speed [mm/s]"
    # 1 m in 1.5 s: 666.7 mm/s on the plotted line
    assert np.max(ax3.lines[0].get_ydata()) == pytest.approx(1e3 / 1.5, rel=1e-12)

    fig10 = by_name["fig10_motion.png"]
    assert [ax.get_ylabel() for ax in fig10.axes] == ["y [mm]", "z - 800 mm [mm]"]
    z_line = fig10.axes[1].lines[1]  # unshaped, measured: 0.2 mm above the end height
    np.testing.assert_allclose(z_line.get_ydata(), 0.2, atol=1e-9)

    z_leg = legend_texts(by_name["fig11_z.png"])
    assert "unshaped: within 1 mm throughout, peak 0.20 mm" in z_leg
    assert "ztd_identified: not within 1 mm in the record, peak 2.00 mm" in z_leg
    y_leg = legend_texts(by_name["fig12_y.png"])
    assert "unshaped: within 1 mm from 2.200 s, peak 3.00 mm" in y_leg
    assert "ztd: within 1 mm from 1.900 s, peak 3.00 mm" in y_leg
    assert not any("2.700" in s for s in z_leg + y_leg)  # never the 3D settle time


@pytest.mark.slow
def test_a_registered_variant_appears_in_every_figure(setup, figures, tmp_path, monkeypatch):
    # the figures iterate the registry: a new variant is one entry, drawn in its own style
    # in each figure whose data it has, in the registry's order
    from cosim.experiment.variants import VARIANTS, ZtdVariant

    style = dict(color="#123456", lw=2.5, ls="-.")
    dummy = ZtdVariant("dummy_new", "a variant registered by this test", style, t_acc=0.25)
    monkeypatch.setitem(VARIANTS, "dummy_new", dummy)
    runs = {
        "dummy_new": synthetic_run(setup, "dummy_new", y_until_s=1.7, z_mm=0.3),
        "unshaped": synthetic_run(setup, "unshaped", y_until_s=2.2, z_mm=0.2),
    }
    programs = {
        "dummy_new": {"t": runs["dummy_new"].t, "p_meas": runs["dummy_new"].p_meas,
                      "p_cmd": runs["dummy_new"].p_cmd,
                      "moves": [{"move_start_s": 0.0, "move_end_s": 1.5}]},
    }  # fmt: skip
    written = plots.write_figures(str(tmp_path), setup, runs, programs)
    assert written == [*plots.FIGURES, "program.png"]  # summary.png is drawn from the summary
    by_name = dict(zip(written, figures, strict=True))
    for name, fig in by_name.items():
        texts = legend_texts(fig)
        mine = [t for t in texts if t.startswith("dummy_new")]
        assert len(mine) == 1, (name, texts)
        lines = [ln for ax in fig.axes for ln in ax.lines if ln.get_label().startswith("dummy_new")]
        assert len(lines) == (2 if name == "fig10_motion.png" else 1), name  # y and z there
        for ln in lines:
            assert ln.get_color() == "#123456" and ln.get_linewidth() == 2.5, name
            assert ln.get_linestyle() == "-.", name
        if name != "program.png":  # registry order: the registered one comes last
            first_unshaped = min(i for i, t in enumerate(texts) if t.startswith("unshaped"))
            assert first_unshaped < texts.index(mine[0]), (name, texts)
    # its fixed t_acc is the registry's, in Fig. 3
    assert "dummy_new (t_acc = 0.25 s), ends 1.500 s" in legend_texts(
        by_name["fig03_arc_velocity.png"]
    )
