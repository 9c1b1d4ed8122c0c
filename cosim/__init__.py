"""Fixed-step co-simulation master, scenarios, metrics, plots, MCAP logs, sweeps, the CLI.

The names most code needs are importable from here (``from cosim import Master, FmuBlock,
load_scenario, run_scenario``), loaded on first use. Bottom to top: ``engine`` (the master,
FMU and generic blocks, traces, SSP), ``experiment`` (scenarios, set-up, plants, variants,
designs, metrics), ``output`` (report, figures, MCAP log, run folder), then ``runner``,
``sweep``, ``commands`` and ``cli``.
"""

from typing import TYPE_CHECKING

from zts_fmu._exports import lazy_exports
from zts_fmu._version import __version__

if TYPE_CHECKING:
    from cosim.engine.fmu_block import FmuBlock, FmuError
    from cosim.engine.master import Master
    from cosim.engine.ssp import SspError, SspSystem, read_ssp
    from cosim.engine.stepping import BlockFailure, RunResult
    from cosim.engine.topology import WiringError
    from cosim.experiment.errors import ScenarioError
    from cosim.experiment.scenario import Scenario, load_scenario, parse_scenario
    from cosim.experiment.setup import build_setup
    from cosim.experiment.ssp_export import export_ssp
    from cosim.output.mcap_log import read_summary
    from cosim.runner import run_scenario, run_variant
    from cosim.sweep import SweepResult, parse_vary, run_sweep

__all__ = [
    "__version__",
    "BlockFailure",
    "FmuBlock",
    "FmuError",
    "Master",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SspError",
    "SspSystem",
    "SweepResult",
    "WiringError",
    "build_setup",
    "export_ssp",
    "load_scenario",
    "parse_scenario",
    "parse_vary",
    "read_ssp",
    "read_summary",
    "run_scenario",
    "run_sweep",
    "run_variant",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
