"""Reporting of a run: the summary dict (summary.json, ``zts run --json``) and its table."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cosim.experiment.resolved import Setup
    from cosim.experiment.scenario import Scenario

__all__ = ["summary_of", "JSON_METRICS", "format_table", "fastest_within_limits"]

PROGRAM_KEYS = (
    "moves",
    "program_end_s",
    "settled_end_s",
    "peak_path_speed",
    "peak_path_acc",
    "limit_ratio",
    "limits_ok",
    "limits",
)

JSON_METRICS = (
    "move_end_s",
    "settle_s",
    "overshoot_mm",
    "overshoot_z_mm",
    "overshoot_y_mm",
    "residual_mm",
    "path_deviation_m",
    "peak_path_speed",
    "peak_path_acc",
    "limit_ratio",
    "limits_ok",
    "failed",
)
"""Per-variant keys of ``zts run --json`` (the contract; summary.json holds every metric).
``failed`` is None, or why the run made no move to measure (its drives faulted,
quick-stopped or never moved: cosim.experiment.wiring.run_failure); such a run has no
settle time and limits_ok false."""


def fastest_within_limits(variants: dict, key: str = "settle_s") -> str | None:
    """The variant that settles first (``key``) among those that hold every limit (a
    failed run holds none)."""
    ok = [
        (m[key], n)
        for n, m in variants.items()
        if m.get("limits_ok") and not m.get("failed") and m.get(key) is not None
    ]
    return min(ok)[1] if ok else None


def summary_of(
    sc: Scenario,
    setup: Setup,
    names: Sequence[str],
    runs: dict[str, Any],
    programs: dict[str, Any],
    run_dir: str | None,
) -> dict[str, Any]:
    """The run summary: "variants" (name -> metrics), "rigid_bound_s", details."""
    from cosim.experiment.metrics import FINE_TOL_M, SETTLE_TOL_M, rigid_floor
    from cosim.experiment.variants import joint_map_of

    # the floor of each settle: the rigid robot's time-optimal move at every hard limit
    # (path speed, the TCP's acceleration vector on arcs too, joint speed, acceleration and
    # torque) along the path, into the band
    floor = rigid_floor(setup.path, setup.limits, joint_map=joint_map_of(setup, setup.path),
                        inverse_dynamics=setup.inverse_dynamics)  # fmt: skip
    variants = {n: runs[n].metrics for n in names}
    return {
        "variants": variants,
        "rigid_bound_s": floor["move_end_s"],
        "rigid_band_s": floor["band_s"][SETTLE_TOL_M],
        "rigid_band_01mm_s": floor["band_s"][FINE_TOL_M],
        "fastest": {
            key: fastest_within_limits(variants, key)
            for key in ("settle_s", "settle_true_s", "settle_01mm_true_s")
        },
        "run_dir": run_dir,
        "mcap": None,
        "scenario": sc.to_dict(),
        "shapers": {n: runs[n].shaper for n in names if runs[n].shaper},
        "identification": None
        if setup.identified is None
        else {k: v for k, v in setup.identified.items() if k != "shaper_obj"},
        "designs": {
            k: {kk: vv for kk, vv in d.items() if kk not in ("obj", "shaper_obj")}
            for k, d in setup.cache.designs.items()
        },
        "orders": {n: runs[n].order for n in names},
        "unshaped_T_s": setup.profile.duration,
        "timing": {n: runs[n].wall_s for n in names},
        "limits": {
            "hard": setup.limits.to_dict(),
            "variants": {n: runs[n].limits for n in names},
        },
        "program": {
            n: {k: v for k, v in r.items() if k in PROGRAM_KEYS}
            for n, r in sorted(programs.items(), key=lambda kv: _order(setup, kv[0]))
        },
    }


def _order(setup: Setup, name: str) -> int:
    names = setup.settings.program.variants
    return names.index(name) if name in names else len(names)


def _fmt(x, spec: str) -> str:
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if x is None else format(x, spec)


def format_table(summary: dict) -> list[str]:
    """The printed table of ``zts run``: one line per variant, then designs and programs."""
    given = summary["scenario"]  # the summary's copy of the scenario's values
    lines = [f"{given['scenario']['name']}: rigid-robot bound {summary['rigid_bound_s']:.3f} s"]
    hard = (summary.get("limits") or {}).get("hard")
    if hard:
        lines.append(
            f"hard limits: path {hard['path_speed']:g} m/s, {hard['path_acc']:g} m/s^2; "
            "joint speed, acceleration and rigid-body torque of the robot file"
            + ("" if given["limits"]["joint_speed"] == "robot" else " (overridden)")
        )
        lines.append(
            "limits: checked on the joint setpoints sent (with CAN also on what the drives "
            "latched), differences at the step; TCP speed and acceleration vector (normal "
            "part included) from their forward kinematics"
        )
    # overshoot (measured TCP) split on the true TCP into past the target and rebound
    cols = ("move end", "settle", "true", "0.1 true", "overshoot", "z", "y", "past",
            "rebound", "residual", "path dev", "limits")  # fmt: skip
    units = ("[s]", "[s]", "[s]", "[s]", "[mm]", "[mm]", "[mm]", "[mm]", "[mm]", "[mm]", "[m]",
             "")  # fmt: skip
    widths = (9, 8, 8, 8, 10, 7, 7, 7, 8, 9, 10, 12)
    nw = max([15, *(len(n) for n in summary["variants"])])
    lines.append(
        f"{'variant':<{nw}} " + " ".join(f"{c:>{w}}" for c, w in zip(cols, widths, strict=True))
    )
    lines.append(f"{'':<{nw}} " + " ".join(f"{u:>{w}}" for u, w in zip(units, widths, strict=True)))
    for n, m in summary["variants"].items():
        lines.append(
            f"{n:<{nw}} {_fmt(m['move_end_s'], '9.3f')} {_fmt(m['settle_s'], '8.3f')} "
            f"{_fmt(m.get('settle_true_s'), '8.3f')} {_fmt(m.get('settle_01mm_true_s'), '8.3f')} "
            f"{_fmt(m['overshoot_mm'], '10.2f')} {_fmt(m['overshoot_z_mm'], '7.2f')} "
            f"{_fmt(m['overshoot_y_mm'], '7.2f')} {_fmt(m.get('overshoot_past_mm'), '7.2f')} "
            f"{_fmt(m.get('rebound_mm'), '8.2f')} {_fmt(m['residual_mm'], '9.2f')} "
            f"{_fmt(m['path_deviation_m'], '10.2e')} {m.get('limits', '-'):>12}"
        )
    for n, m in summary["variants"].items():
        if m.get("failed"):
            lines.append(f"{n}: FAILED, no move to measure: {m['failed']}")
    for n, m in summary["variants"].items():
        if m.get("t_acc_s") is not None and not m.get("failed"):
            how = "auto, within the hard limits" if m.get("t_acc_auto") else "fixed"
            cost = (
                "zero delay" if m["delay_s"] == 0.0 else f"delay {m['delay_s']:.3f} s left"
            )
            held = "" if m.get("limits_ok", True) else f", over the hard limits ({m['limits']})"
            lines.append(f"{n}: t_acc = {m['t_acc_s']:.3f} s ({how}): {cost}{held}")
    ident = summary.get("identification")
    if ident and ident.get("band_hz"):
        lo, hi = ident["band_hz"]
        joints = ", ".join(str(j) for j in ident["kept"])
        lines.append(f"ztd_identified: shaper designed for {lo:.2f}-{hi:.2f} Hz (joints {joints})")
    elif ident and ident.get("fallback"):
        lines.append(f"ztd_identified: {ident['fallback']}")
    for name, pr in summary.get("program", {}).items():
        settles = []
        for k, mv in enumerate(pr["moves"]):
            st = mv["settle_s"]
            settles.append(
                f"{k + 1}: " + ("-" if st is None else f"{st - mv['move_end_s']:+.3f} s")
            )
        lines.append(
            f"program {name:<15} ends {pr['program_end_s']:.3f} s; settle after each move "
            + ", ".join(settles)
            + f"; limits {pr.get('limits', '-')}"
        )
    designs = summary.get("designs") or {}
    for key, name, band_key in (
        ("settle", "settle_optimal", "settle_true_s"),
        ("settle_fine", "settle_optimal_fine", "settle_01mm_true_s"),
    ):
        d = designs.get(key)
        if not d or name not in summary["variants"]:
            continue
        got = summary["variants"][name].get(band_key)
        sim = d.get("simulated_settle_s")
        lines.append(
            f"{name}: designed for {d['band_m'] * 1e3:g} mm from the unshaped run, "
            f"{d['impulses']} impulses over {d['duration']:.3f} s; first-order prediction "
            f"{d['predicted_settle_s']:.3f} s, "
            + ("" if sim is None else f"co-simulated {sim:.3f} s into that band, ")
            + ("never settled" if got is None else f"settled at {got:.3f} s (true TCP)")
        )
    fast = summary.get("fastest") or {}
    if "rigid_band_s" in summary:
        lines.append(
            f"rigid robot at the hard limits: within 1 mm from {summary['rigid_band_s']:.3f} s, "
            f"0.1 mm from {summary['rigid_band_01mm_s']:.3f} s (the floor)"
        )
    v = summary["variants"]
    for key, what, margin_key in (
        ("settle_s", "1 mm (measured)", "band_margin_mm"),
        ("settle_true_s", "1 mm (true TCP)", "band_margin_mm"),
        ("settle_01mm_true_s", "0.1 mm (true TCP)", "band_margin_01mm_mm"),
    ):
        n = fast.get(key)
        if n is not None:
            m = v[n]
            margin = m.get(margin_key)
            # the margin: how far the true TCP stays inside the band's edge once settled
            extra = "" if margin is None else f", true TCP {margin:.3f} mm inside the band's edge"
            lines.append(
                f"fastest within every limit to {what}: {n} at {m[key]:.3f} s{extra}"
            )
    lines.append(f"run folder: {summary['run_dir']}")
    return lines
