"""The "everything" test FMUs (FMI 2.0 and 3.0): C sources and hand-written model
descriptions in tests/fmus/, compiled with the project's compiler settings and zipped.

They are written from the FMI 2.0.4 and 3.0 standards, independent of the project's FMU
glue, to exercise what the master must handle in any FMU: every variable type as
parameter, input and output (FMI 3 adds Float32, the eight integer types and Binary),
a terminate request (FMI 3 terminateSimulation, FMI 2 fmi2Discard with fmi2Terminated),
an event-driven output (a counter that changes only at k period), a resource file read at
instantiation, an FMI 3 array (and FMI 2 indexed scalars). Their behaviour is in
tests/fmus/everything.h.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

from zts_fmu.fmu import platform_folder
from zts_fmu.toolchain import C_SOURCE_DIR, compile_shared

HERE = Path(__file__).resolve().parent / "fmus"
RESOURCE_VALUE = 0.125  # resources/offset.txt, read by the FMU at instantiation


def build_everything_fmu(fmi_version: int, out: Path) -> Path:
    """Compile and package everything<fmi_version>.fmu into the folder ``out``."""
    ident = f"everything{fmi_version}"
    plat, suffix = platform_folder(fmi_version)
    with tempfile.TemporaryDirectory(prefix="zts-everything-") as tmp:
        stage = Path(tmp)
        compile_shared(
            [HERE / f"{ident}.c", HERE / f"stubs{fmi_version}.c"],
            stage / "binaries" / plat / f"{ident}{suffix}",
            include_dirs=[HERE, C_SOURCE_DIR / "fmi"],
        )
        shutil.copy(HERE / f"{ident}.xml", stage / "modelDescription.xml")
        (stage / "resources").mkdir()
        (stage / "resources" / "offset.txt").write_text(f"{RESOURCE_VALUE!r}\n")
        src = stage / "sources"
        src.mkdir()
        for name in (f"{ident}.c", f"stubs{fmi_version}.c", "everything.h"):
            shutil.copy(HERE / name, src / name)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{ident}.fmu"
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(stage.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(stage).as_posix())
    return path


def build_resizable_fmu(out: Path) -> Path:
    """Compile and package resizable3.fmu (FMI 3, arrays sized by the structural parameter
    n, tests/fmus/resizable3.c) into the folder ``out``."""
    plat, suffix = platform_folder(3)
    with tempfile.TemporaryDirectory(prefix="zts-resizable-") as tmp:
        stage = Path(tmp)
        compile_shared([HERE / "resizable3.c", HERE / "resizable3_stubs.c"],
                       stage / "binaries" / plat / f"resizable3{suffix}",
                       include_dirs=[HERE, C_SOURCE_DIR / "fmi"])  # fmt: skip
        shutil.copy(HERE / "resizable3.xml", stage / "modelDescription.xml")
        out.mkdir(parents=True, exist_ok=True)
        path = out / "resizable3.fmu"
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(stage.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(stage).as_posix())
    return path
