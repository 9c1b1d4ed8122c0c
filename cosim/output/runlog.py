"""Logging of a run: the MCAP file with joint states, TCP poses, s and the metrics."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cosim.experiment.scenario import Scenario

__all__ = ["write_mcap"]


def write_mcap(
    path: str,
    sc: Scenario,
    runs: dict[str, Any],
    summary: dict[str, Any],
    programs: dict[str, Any] | None = None,
    start_ns: int | None = None,
) -> dict[str, Any]:
    """The run log (cosim.output.mcap_log.write_run_log): rate from ``log.rate_hz``."""
    from cosim.output.mcap_log import write_run_log

    return write_run_log(path, sc, runs, summary, programs, start_ns=start_ns)
