"""Trust: the C core cache is private and keyed by sources, compiler and flags."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from zts_fmu import toolchain

LOAD = (
    "from zts_fmu.blocks.core import core_library; from zts_fmu.toolchain import cache_dir; "
    "core_library(); "
    "print(sorted(p.name for p in cache_dir().iterdir()))"
)


def _load_in_child(cache: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ZTS_CACHE_DIR=cache)
    return subprocess.run(
        [sys.executable, "-c", LOAD], env=env, capture_output=True, text=True, timeout=120
    )


def test_cache_is_created_private_and_the_library_is_private(tmp_path):
    cache = tmp_path / "deep" / "cache"
    proc = _load_in_child(str(cache))
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700
    libs = [p for p in cache.iterdir() if p.name.startswith("ztd_core-")]
    assert len(libs) == 1 and libs[0].suffix == ".so"
    assert stat.S_IMODE(os.stat(libs[0]).st_mode) & 0o077 == 0
    assert not [p for p in cache.iterdir() if p.name.endswith(".tmp")]


def test_a_library_others_can_write_is_refused(tmp_path):
    cache = tmp_path / "cache"
    assert _load_in_child(str(cache)).returncode == 0
    (lib,) = [p for p in cache.iterdir() if p.name.startswith("ztd_core-")]
    os.chmod(lib, 0o777)
    proc = _load_in_child(str(cache))
    assert proc.returncode != 0
    assert "CacheTrustError" in proc.stderr and "writable by group or others" in proc.stderr


def test_a_shared_cache_folder_is_refused(tmp_path, monkeypatch):
    cache = tmp_path / "open"
    cache.mkdir()
    os.chmod(cache, 0o777)
    monkeypatch.setenv("ZTS_CACHE_DIR", str(cache))
    with pytest.raises(toolchain.CacheTrustError, match="mode 777"):
        toolchain.cache_dir()


def test_a_file_of_another_user_is_refused(tmp_path, monkeypatch):
    f = tmp_path / "lib.so"
    f.write_bytes(b"\x7fELF")
    os.chmod(f, 0o700)
    toolchain.check_private(f)  # ours: accepted
    real = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: real + 1)
    with pytest.raises(toolchain.CacheTrustError, match=f"belongs to user id {real}"):
        toolchain.check_private(f)


def test_a_symlink_in_the_cache_is_refused(tmp_path):
    target = tmp_path / "elsewhere.so"
    target.write_bytes(b"x")
    link = tmp_path / "ztd_core-0123.so"
    link.symlink_to(target)
    with pytest.raises(toolchain.CacheTrustError, match="symbolic link"):
        toolchain.check_private(link)


def test_cache_key_changes_with_sources_flags_and_compiler(tmp_path):
    a = tmp_path / "a.c"
    a.write_text("int f(void) { return 1; }\n")
    base = toolchain.sources_digest([a], flags=("-lm",))
    assert toolchain.sources_digest([a], flags=("-lm",)) == base
    assert toolchain.sources_digest([a], flags=("-lm", "-DX=1")) != base
    cc = toolchain.find_c_compiler()
    assert toolchain.sources_digest([a], flags=("-lm",), compiler=cc) != base
    a.write_text("int f(void) { return 2; }\n")
    assert toolchain.sources_digest([a], flags=("-lm",)) != base
