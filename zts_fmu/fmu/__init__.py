"""Build FMI 2.0 and 3.0 co-simulation FMUs from one variable table over the shared C glue.

One table of variables per model (``table.Variable``) generates the value-reference header
(``config.h``), the variable index (``config.c``) and both ``modelDescription.xml`` files,
so value references cannot drift apart (they are kept by hand in the Reference FMUs). The
sources are compiled with the machine's C compiler and the house flags into
``binaries/<platform>/``, and shipped in ``sources/`` (with ``buildDescription.xml`` for
FMI 3) so that an importer can rebuild them.

Modules: ``table`` (variables, units, derived layout), ``render`` (C and XML),
``compiler`` (sources, flags, platform folder), ``package`` (build, zip, atomic rename),
and one table per model: ``shaper``, ``planner``, ``passthrough``, ``lti``. A new model is
a C file over ``fmu_model.h`` and a module with its table.
"""

from zts_fmu.blocks.core import MAX_IMPULSES
from zts_fmu.fmu.compiler import CCompilerError, platform_folder
from zts_fmu.fmu.lti import build_lti_fmu, lti_me_spec, lti_spec
from zts_fmu.fmu.package import BuiltFmu, build_fmu, instantiation_token
from zts_fmu.fmu.passthrough import build_passthrough_fmu, passthrough_spec
from zts_fmu.fmu.planner import build_planner_fmu, planner_spec
from zts_fmu.fmu.render import (
    render_build_description,
    render_config_c,
    render_config_h,
    render_model_description,
)
from zts_fmu.fmu.shaper import AMPLITUDE_NORMALISE_TOL, build_shaper_fmu, shaper_spec
from zts_fmu.fmu.table import FmuBuildError, Member, ModelSpec, Variable, members, value_references

__all__ = [
    "FmuBuildError",
    "CCompilerError",
    "Variable",
    "ModelSpec",
    "Member",
    "BuiltFmu",
    "MAX_IMPULSES",
    "AMPLITUDE_NORMALISE_TOL",
    "platform_folder",
    "members",
    "value_references",
    "instantiation_token",
    "render_config_h",
    "render_config_c",
    "render_model_description",
    "render_build_description",
    "build_fmu",
    "shaper_spec",
    "build_shaper_fmu",
    "lti_spec",
    "lti_me_spec",
    "build_lti_fmu",
    "passthrough_spec",
    "build_passthrough_fmu",
    "planner_spec",
    "build_planner_fmu",
]
