"""summary.png: one row a variant, the floor, the verdict; the grid p95 where it ran."""

from __future__ import annotations

import pytest

from cosim.output.figures.summary import grid_p95, summary_figure, write_summary_figure


def _summary(**extra):
    v = {
        "unshaped": {"settle_s": 2.54, "settle_true_s": 2.535, "limits_ok": True, "limits": "ok"},
        "ztd_paper": {"settle_s": 2.04, "settle_true_s": 2.04, "limits_ok": False,
                      "limits": "a +33 %"},
        "ztd_identified": {"settle_s": 1.581, "settle_true_s": 1.581, "limits_ok": True,
                           "limits": "ok", "grid_p95_settle_s": 1.7},
        "jerk_limited": {"settle_s": None, "settle_true_s": None, "limits_ok": True,
                         "limits": "ok"},
    }  # fmt: skip
    return {"variants": v, "rigid_band_s": 1.468, "fastest": {"settle_s": "ztd_identified"},
            **extra}  # fmt: skip


def test_grid_p95_reads_either_place():
    s = _summary(robustness={"unshaped": {"p95_settle_true_s": 2.9}})
    assert grid_p95(s, "ztd_identified", "settle_s") == 1.7
    assert grid_p95(s, "unshaped", "settle_true_s") == 2.9
    assert grid_p95(s, "unshaped", "settle_s") is None


def test_the_figure_names_the_fastest_within_the_limits_and_the_floor(tmp_path):
    from cosim.output.figures import pyplot

    plt = pyplot()
    fig = summary_figure(plt, _summary())
    ax = fig.axes[0]
    assert ax.get_title() == (
        "fastest within every hard limit: ztd_identified at 1.581 s, 113 ms above the rigid floor"
    )
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["jerk_limited", "ztd_identified", "ztd_paper", "unshaped"]
    texts = [t.get_text() for t in ax.texts]
    assert "a +33 %" in texts and " rigid floor 1.468 s" in texts and " 1.581" in texts
    assert "diamond: p95 over the plant grid" in ax.get_xlabel()
    plt.close(fig)
    name = write_summary_figure(tmp_path, _summary())
    data = (tmp_path / name).read_bytes()
    assert name == "summary.png" and data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_every_run_folder_has_the_summary_figure(tmp_path, workers):
    # workers > 1 draws the other figures in forked processes; summary.png is drawn either way
    from cosim.experiment.scenario import parse_scenario
    from cosim.runner import run_scenario

    sc = parse_scenario('[scenario]\nduration = 2.5\nvariants = ["unshaped", "ztd"]\n'
                            "[program]\nrun = false\n")  # fmt: skip
    summary = run_scenario(sc, tmp_path / "o", quiet=True, workers=workers)
    assert summary["figures"][-1] == "summary.png"
    png = (tmp_path / "o" / "summary.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
