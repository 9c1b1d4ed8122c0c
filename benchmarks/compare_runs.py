"""Compare two `zts run` folders: summary.json to a tolerance, the other files byte for byte.

Numbers in summary.json agree when |a - b| <= tol * max(1, |a|, |b|) (default 1e-9);
timings, paths and the run's cost (``cost``, ``timing``, ``wall_s``, ``run_dir``, ``mcap``,
``figures``) are left out; other keys must match exactly (strings, booleans, None, lists
of the same length). Prints every difference beyond the tolerance, the largest difference
within it per key, and which PNG / MCAP files differ in their bytes (figures and logs carry
the same floats to their last digits, so they differ whenever a number does).

    python benchmarks/compare_runs.py OLD_RUN NEW_RUN [--tol 1e-9] [--quiet]

Exit status 0 when summary.json agrees within the tolerance (the byte comparison of the
other files is reported, not judged), 1 otherwise.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import math
import os
import sys

SKIP = {"timing", "wall_s", "run_dir", "mcap", "figures", "cost"}


def _walk(a, b, path, tol, out, near):
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        if a != b:
            out.append(f"{path}: {a!r} != {b!r}")
        return
    if isinstance(a, int | float) and isinstance(b, int | float):
        fa, fb = float(a), float(b)
        if math.isnan(fa) or math.isnan(fb):
            if not (math.isnan(fa) and math.isnan(fb)):
                out.append(f"{path}: {a!r} != {b!r}")
            return
        d = abs(fa - fb)
        scale = max(1.0, abs(fa), abs(fb))
        if d > tol * scale:
            out.append(f"{path}: {a!r} != {b!r} (difference {d:.3g})")
        elif d:
            key = path.split("[")[0]
            near[key] = max(near.get(key, 0.0), d / scale)
        return
    if type(a) is not type(b):
        out.append(f"{path}: {type(a).__name__} {a!r:.60} != {type(b).__name__} {b!r:.60}")
        return
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k in SKIP:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in b else 'old'}")
                continue
            _walk(a[k], b[k], f"{path}/{k}", tol, out, near)
    elif isinstance(a, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} entries != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _walk(x, y, f"{path}[{i}]", tol, out, near)
    elif a != b:
        out.append(f"{path}: {a!r:.80} != {b!r:.80}")


def compare(old: str, new: str, tol: float = 1e-9) -> tuple[list[str], dict, list[str]]:
    """(differences beyond tol, largest relative difference within it per key, files whose
    bytes differ) of two run folders."""
    with open(os.path.join(old, "summary.json")) as f:
        a = json.load(f)
    with open(os.path.join(new, "summary.json")) as f:
        b = json.load(f)
    out: list[str] = []
    near: dict[str, float] = {}
    _walk(a, b, "", tol, out, near)
    files = sorted(set(os.listdir(old)) | set(os.listdir(new)))
    bytes_differ = []
    for name in files:
        if name == "summary.json":
            continue
        pa, pb = os.path.join(old, name), os.path.join(new, name)
        if not (os.path.exists(pa) and os.path.exists(pb)):
            bytes_differ.append(f"{name} (only in {'new' if os.path.exists(pb) else 'old'})")
        elif not filecmp.cmp(pa, pb, shallow=False):
            bytes_differ.append(name)
    return out, near, bytes_differ


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--quiet", action="store_true", help="only the verdict and counts")
    args = ap.parse_args(argv)
    out, near, differ = compare(args.old, args.new, args.tol)
    if not args.quiet:
        for line in out:
            print("DIFF", line)
        for key, d in sorted(near.items(), key=lambda kv: -kv[1]):
            print(f"within {args.tol:g}: {key}: largest relative difference {d:.3g}")
        for name in differ:
            print("bytes differ:", name)
    verdict = "agree" if not out else f"{len(out)} differences beyond {args.tol:g}"
    print(f"summary.json: {verdict}; {len(near)} keys differ within it; "
          f"{len(differ)} other files differ in their bytes")  # fmt: skip
    return 0 if not out else 1


if __name__ == "__main__":
    sys.exit(main())
