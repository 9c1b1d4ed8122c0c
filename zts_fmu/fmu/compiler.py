"""Find an FMU's C sources and compile them into its binary with the house flags."""

from __future__ import annotations

import platform
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from zts_fmu.fmu.table import FmuBuildError, ModelSpec
from zts_fmu.toolchain import C_SOURCE_DIR, CCompilerError, compile_shared

__all__ = [
    "CCompilerError",
    "FMI_HEADERS",
    "GLUE_SOURCES",
    "GLUE_HEADERS",
    "platform_folder",
    "source_path",
    "model_sources",
    "copy_sources",
    "compile_fmu",
]

FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
# the glue every model is compiled with: the per-standard file and the shared one
GLUE_SOURCES = {2: ("fmi2_glue.c", "fmu_glue.c"), 3: ("fmi3_glue.c", "fmu_glue.c")}
GLUE_HEADERS = ("fmu_glue.h", "fmu_model.h", "fmu_state.h")


def platform_folder(fmi_version: int) -> tuple[str, str]:
    """(binaries sub-folder, shared-library suffix) of this machine for an FMI version.

    Raises
    ------
    FmuBuildError
        An operating system or architecture the builder does not know.
    """
    machine = platform.machine().lower()
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}
    if machine not in arch:
        raise FmuBuildError(f"machine architecture {machine!r} is not supported by the builder")
    if sys.platform.startswith("linux"):
        system, suffix, fmi2 = "linux", ".so", "linux64"
    elif sys.platform == "darwin":
        system, suffix, fmi2 = "darwin", ".dylib", "darwin64"
    else:
        raise FmuBuildError(
            f"platform {sys.platform!r}: the builder compiles with cc on Linux and macOS only"
        )
    return (fmi2 if fmi_version == 2 else f"{arch[machine]}-{system}"), suffix


def source_path(name: str, extra_dirs: Sequence[str | Path] = ()) -> Path:
    """A C file of the glue, the core or a model: the model's own folders first."""
    for base in (*map(Path, extra_dirs), C_SOURCE_DIR / "models", C_SOURCE_DIR):
        if (base / name).exists():
            return base / name
    raise FmuBuildError(f"C source {name!r} not found in the zts_fmu/c folder")


def model_sources(spec: ModelSpec, fmi_version: int) -> list[str]:
    """Every file copied into sources/ except the generated ones and the FMI headers."""
    me = ("fmu_me.c",) if spec.model_exchange else ()
    return [*GLUE_SOURCES[fmi_version], *me, *GLUE_HEADERS, spec.model_source,
            spec.model_header, *spec.extra_sources]  # fmt: skip


def copy_sources(spec: ModelSpec, fmi_version: int, dest: Path) -> None:
    """Copy the model's, the glue's and the FMI headers' files into ``dest``."""
    for name in model_sources(spec, fmi_version):
        shutil.copy2(source_path(name, spec.source_dirs), dest / name)
    for name in FMI_HEADERS[fmi_version]:
        shutil.copy2(C_SOURCE_DIR / "fmi" / name, dest / name)
    shutil.copy2(C_SOURCE_DIR / "fmi" / "LICENSE.txt", dest / "LICENSE-FMI-headers.txt")


def compile_fmu(src: Path, c_files: Sequence[str], lib: Path) -> Path:
    """Compile ``c_files`` in ``src`` into the shared library ``lib``.

    -fvisibility=hidden: only the FMI functions are exported, so two FMUs (or the ctypes
    core) in one process never bind to each other's internal symbols.
    """
    return compile_shared(
        [src / n for n in c_files], lib, include_dirs=[src], extra_flags=("-fvisibility=hidden",)
    )
