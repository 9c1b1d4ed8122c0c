"""The machine's C compiler and the private cache that compiled libraries are loaded from.

The C core's ctypes binding (zts_fmu.blocks.core) and the FMU builder (zts_fmu.fmu) both
compile with these helpers and the same house flags; a library is loaded only from a
folder that belongs to the user and that nobody else can write.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from zts_fmu.errors import ZtsError

__all__ = [
    "C_SOURCE_DIR",
    "C_FLAGS",
    "CCompilerError",
    "CacheTrustError",
    "check_private",
    "find_c_compiler",
    "compile_shared",
    "cache_dir",
    "sources_digest",
    "cached_library",
]

C_SOURCE_DIR = Path(__file__).resolve().parent / "c"


# The house flags (STYLE.md: Reference FMUs); -lm for isfinite/floor/ceil on glibc.
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-fPIC", "-shared")


class CCompilerError(ZtsError, RuntimeError):
    """No C compiler on the machine, or the C sources failed to compile."""


def find_c_compiler() -> str:
    """Path of the C compiler: ``$CC`` if set, else cc, else gcc, else clang.

    Raises
    ------
    CCompilerError
        None found; the message says what to install.
    """
    env = os.environ.get("CC")
    candidates = [env] if env else []
    candidates += ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    raise CCompilerError(
        "no C compiler found (looked for $CC, cc, gcc, clang): install one, "
        "e.g. 'apt-get install gcc' or 'xcode-select --install'"
    )


def compile_shared(
    sources: Sequence[Path],
    output: Path,
    *,
    include_dirs: Sequence[Path] = (),
    defines: Sequence[str] = (),
    extra_flags: Sequence[str] = (),
) -> Path:
    """Compile C sources into one shared library with the house flags.

    Parameters
    ----------
    sources : C files
    output : path of the library to write
    include_dirs : extra ``-I`` directories
    defines : ``NAME`` or ``NAME=VALUE`` macro definitions
    extra_flags : more compiler flags after the house ones

    Returns
    -------
    Path : ``output``

    Raises
    ------
    CCompilerError
        No compiler, or the compiler failed (its first error lines are in the message).
    """
    cc = find_c_compiler()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, *C_FLAGS, *extra_flags]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [f"-D{d}" for d in defines]
    cmd += [str(s) for s in sources]
    cmd += ["-o", str(output), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.splitlines() if "error" in ln][:3]
        detail = "; ".join(lines) or proc.stderr.strip()[:400]
        raise CCompilerError(f"compiling {output.name} failed: {detail}")
    return output


def cache_dir() -> Path:
    """Directory for compiled artefacts: created private (0700), refused if others can write it.

    A shared library in it is loaded into this process, so the folder must belong to the
    user and be writable by nobody else (see :func:`check_private`).

    Raises
    ------
    CacheTrustError
        The folder belongs to another user or is writable by group or others.
    """
    root = os.environ.get("ZTS_CACHE_DIR")
    if root:
        path = Path(root)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "zts"
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    check_private(path)
    return path


class CacheTrustError(ZtsError, PermissionError):
    """A cached library or its folder could be replaced by someone else: it is not loaded."""


def check_private(path: Path) -> None:
    """Refuse ``path`` unless it is owned by this user and not writable by group or others.

    A symbolic link is refused too (its target could change under us).
    """
    st = os.lstat(path)
    kind = "folder" if stat.S_ISDIR(st.st_mode) else "file"
    if stat.S_ISLNK(st.st_mode):
        raise CacheTrustError(f"C core cache: {str(path)!r} is a symbolic link; remove it")
    getuid = getattr(os, "getuid", None)
    if getuid is not None and st.st_uid != getuid():
        raise CacheTrustError(
            f"C core cache: {kind} {str(path)!r} belongs to user id {st.st_uid}, not to you "
            f"({getuid()}); set ZTS_CACHE_DIR to a folder of your own"
        )
    if os.name == "posix" and st.st_mode & 0o022:
        raise CacheTrustError(
            f"C core cache: {kind} {str(path)!r} is writable by group or others "
            f"(mode {stat.S_IMODE(st.st_mode):o}); run 'chmod go-w' on it or remove it"
        )


def sources_digest(paths: Sequence[Path], *, compiler: str = "", flags: Sequence[str] = ()) -> str:
    """Cache key: the sources' names and bytes, the compiler and every flag it is given."""
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    h.update("\0".join((*C_FLAGS, *flags)).encode() + b"\0")
    if compiler:
        st = os.stat(compiler)
        h.update(f"{os.path.realpath(compiler)}\0{st.st_size}\0{st.st_mtime_ns}".encode())
    return h.hexdigest()[:16]


def cached_library(stem: str, source: Path, *headers: Path) -> ctypes.CDLL:
    """``source`` compiled once into the private cache (keyed by its bytes, the
    ``headers``', the compiler and the flags) and loaded; the C core, the C IK, the compiled
    robot step and the FMI 2 logger each load theirs through here.

    Raises
    ------
    CCompilerError
        No C compiler, or the sources failed to compile.
    CacheTrustError
        The cache folder or the library could be replaced by someone else.
    """
    include = source.parent
    flags = (f"-I{include}", "-lm")
    folder = cache_dir()
    digest = sources_digest([source, *headers], compiler=find_c_compiler(), flags=flags)
    lib_path = folder / f"{stem}-{digest}.so"
    if not os.path.lexists(lib_path):
        fd, tmp_name = tempfile.mkstemp(prefix=f".{stem}-", suffix=".tmp", dir=folder)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            compile_shared([source], tmp, include_dirs=[include])
            os.chmod(tmp, 0o700)  # the compiler's umask may have left it group-writable
            os.replace(tmp, lib_path)  # atomic: parallel processes may race here
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.remove(tmp)
    check_private(lib_path)
    return ctypes.CDLL(str(lib_path))
