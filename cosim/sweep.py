"""Parameter sweeps: many co-simulations on a local process pool, or on a Dask cluster.

A sweep varies ``section.key`` values of a scenario over a grid (``KEY=LO:HI:N``, the
Cartesian product of all axes), runs a job on every point, and collects one row of
scalar results per point. A point whose job fails (it raises, or its worker dies) is
reported with its parameters and its error; the other points are kept. Results go to
CSV and npz tables and a heat map over the first two axes.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.scenario import Scenario, ScenarioError, _split_key
from zts_fmu.errors import ZtsError

__all__ = [
    "SweepAxis",
    "SweepError",
    "SweepResult",
    "parse_vary",
    "grid_points",
    "run_sweep",
    "run_point",
]


class SweepError(ZtsError, ValueError):
    """A sweep specification is invalid (bad --vary text, worker count, address)."""


@dataclass(frozen=True)
class SweepAxis:
    """One varied scenario key and its values (N points from LO to HI, both included)."""

    key: str
    values: tuple[float, ...]


def parse_vary(spec: str) -> SweepAxis:
    """Parse ``KEY=LO:HI:N`` (N >= 1 evenly spaced values; N = 1 gives LO).

    Raises
    ------
    SweepError
        Naming the bad part: missing '=', an unknown key, a non-number, N < 1.
    """
    if not isinstance(spec, str) or "=" not in spec:
        raise SweepError(
            f"--vary {spec!r}: expected KEY=LO:HI:N, e.g. plant.frequency_scale=0.8:1.2:5"
        )
    key, rng = spec.split("=", 1)
    key = key.strip()
    try:
        _split_key(key)
    except ScenarioError as exc:
        raise SweepError(f"--vary {spec!r}: {exc}") from None
    parts = rng.split(":")
    if len(parts) != 3:
        raise SweepError(f"--vary {spec!r}: the range must be LO:HI:N, got {rng!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise SweepError(
            f"--vary {spec!r}: LO and HI must be numbers, got {parts[0]!r}, {parts[1]!r}"
        ) from None
    try:
        n = int(parts[2])
    except ValueError:
        raise SweepError(f"--vary {spec!r}: N must be an integer, got {parts[2]!r}") from None
    if n < 1:
        raise SweepError(f"--vary {spec!r}: N = {n} must be >= 1")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SweepError(f"--vary {spec!r}: LO and HI must be finite")
    if n > 1 and not lo < hi:
        raise SweepError(f"--vary {spec!r}: LO = {lo:g} must be below HI = {hi:g} for N = {n}")
    if n > 10_000:
        raise SweepError(f"--vary {spec!r}: N = {n} values on one axis is more than 10000")
    values = (lo,) if n == 1 else tuple(float(v) for v in np.linspace(lo, hi, n))
    return SweepAxis(key, values)


def grid_points(axes: Sequence[SweepAxis]) -> list[dict[str, float]]:
    """Every combination of axis values, the last axis varying fastest."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise SweepError(f"a key is varied twice: {keys}")
    return [
        dict(zip(keys, combo, strict=True))
        for combo in itertools.product(*(a.values for a in axes))
    ]


def run_point(
    job: Callable[[Scenario], Mapping[str, float]], scenario: Scenario, overrides: dict
) -> dict:
    """Run one point; never raises: returns {"ok", "metrics", "error", "wall_s"}."""
    t0 = time.perf_counter()
    try:
        metrics = dict(job(scenario.replace(overrides)))
        return {"ok": True, "metrics": metrics, "error": "", "wall_s": time.perf_counter() - t0}
    except Exception as exc:  # a failed point is a row with its error, not a lost sweep
        msg = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        if not isinstance(exc, ZtsError):
            tb = traceback.extract_tb(exc.__traceback__)
            if tb:
                msg += f" (at {os.path.basename(tb[-1].filename)}:{tb[-1].lineno})"
        return {"ok": False, "metrics": {}, "error": msg, "wall_s": time.perf_counter() - t0}


@dataclass
class SweepResult:
    """Rows of a sweep: parameters, metrics (NaN where missing), status and error per point."""

    axes: list[SweepAxis]
    points: list[dict[str, float]]
    rows: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0
    workers: int = 1
    backend: str = "process"

    @property
    def metric_names(self) -> list[str]:
        names: list[str] = []
        for r in self.rows:
            for k in r["metrics"]:
                if k not in names:
                    names.append(k)
        return names

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The failed points: parameters and error."""
        return [{"params": r["params"], "error": r["error"]} for r in self.rows if not r["ok"]]

    def column(self, metric: str) -> np.ndarray:
        """One metric over the points (NaN where the point failed or lacks it)."""
        out = np.full(len(self.rows), np.nan)
        for i, r in enumerate(self.rows):
            v = r["metrics"].get(metric)
            if isinstance(v, int | float) and v is not None:
                out[i] = float(v)
        return out

    def grid(self, metric: str) -> np.ndarray:
        """One metric reshaped to the axes' grid (axis order as given)."""
        return self.column(metric).reshape([len(a.values) for a in self.axes])

    def to_csv(self, path: str | os.PathLike) -> None:
        """One row per point: the varied keys, every metric, ok, error, wall_s."""
        keys = [a.key for a in self.axes]
        names = self.metric_names
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(keys + names + ["ok", "error", "wall_s"])
            for r in self.rows:
                w.writerow(
                    [repr(r["params"][k]) for k in keys]
                    + ["" if r["metrics"].get(m) is None else repr(r["metrics"][m]) for m in names]
                    + [int(r["ok"]), r["error"], f"{r['wall_s']:.4f}"]
                )

    def to_npz(self, path: str | os.PathLike) -> None:
        """Arrays: one per varied key and per metric (over the points), ok, error text."""
        arrays: dict[str, np.ndarray] = {}
        for a in self.axes:
            arrays[f"param:{a.key}"] = np.array([r["params"][a.key] for r in self.rows])
        for m in self.metric_names:
            arrays[f"metric:{m}"] = self.column(m)
        arrays["ok"] = np.array([r["ok"] for r in self.rows])
        arrays["error"] = np.array([r["error"] for r in self.rows])
        np.savez(path, **arrays)

    def heatmap(self, path: str | os.PathLike, metric: str, *, title: str | None = None) -> None:
        """A PNG of one metric over the first two axes (a line over one axis); failed = grey."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        vals = self.column(metric)
        fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
        if len(self.axes) >= 2:
            a0, a1 = self.axes[0], self.axes[1]
            grid = vals.reshape([len(a.values) for a in self.axes])
            grid = grid.reshape(len(a0.values), len(a1.values), -1)[:, :, 0]
            ax.set_facecolor("0.75")  # failed points show the background
            mesh = ax.pcolormesh(
                _edges(a1.values), _edges(a0.values), np.ma.masked_invalid(grid), shading="flat"
            )
            fig.colorbar(mesh, ax=ax, label=metric)
            ax.set_xlabel(a1.key)
            ax.set_ylabel(a0.key)
        else:
            a0 = self.axes[0]
            ax.plot(a0.values, vals, "o-")
            ax.set_xlabel(a0.key)
            ax.set_ylabel(metric)
            ax.grid(True, alpha=0.3)
        ax.set_title(title or f"{metric} over the sweep ({len(self.rows)} runs)")
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def run_sweep(
    scenario: Scenario,
    axes: Sequence[SweepAxis],
    job: Callable[[Scenario], Mapping[str, float]],
    *,
    workers: int | None = None,
    dask_address: str | None = None,
    dask_client=None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run ``job`` on every grid point of ``axes`` over ``scenario``.

    Parameters
    ----------
    scenario : the base scenario
    axes : the varied keys (every point is checked before anything runs)
    job : picklable callable(Scenario) -> mapping of scalar results
    workers : int >= 1, local processes (default: CPU count); 1 runs in this process
    dask_address : str, scheduler address (``tcp://host:8786``): run on that cluster
    dask_client : a distributed.Client to use instead of connecting to an address
    progress : callable(done, total), called as points finish

    Returns
    -------
    SweepResult
        Rows in grid order, failed points included with their error.
    """
    axes = list(axes)
    if not axes:
        raise SweepError("a sweep needs at least one --vary KEY=LO:HI:N")
    points = grid_points(axes)
    for p in points:  # a bad value fails here, before any run, naming the key
        scenario.replace(p)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise SweepError(f"workers = {workers!r}: it must be an integer >= 1")
    t0 = time.perf_counter()
    results: list[dict | None] = [None] * len(points)
    done = 0

    def finish(i, res):
        nonlocal done
        results[i] = res
        done += 1
        if progress is not None:
            progress(done, len(points))

    if dask_client is not None or dask_address is not None:
        backend = "dask"
        n_workers = _run_dask(scenario, points, job, dask_address, dask_client, finish)
    elif workers == 1:
        backend, n_workers = "serial", 1
        for i, p in enumerate(points):
            finish(i, run_point(job, scenario, p))
    else:
        backend = "process"
        n_workers = workers or os.cpu_count() or 1
        _run_pool(scenario, points, job, n_workers, finish)
    rows = []
    for p, r in zip(points, results, strict=True):
        r = r or _failure("no result")
        rows.append({"params": p, **r})
    return SweepResult(axes, points, rows, time.perf_counter() - t0, n_workers, backend)


def _run_pool(scenario, points, job, n_workers, finish) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    broken: list[int] = []
    with ProcessPoolExecutor(max_workers=n_workers) as pool:
        futs = {pool.submit(run_point, job, scenario, p): i for i, p in enumerate(points)}
        for fut in as_completed(futs):
            i = futs[fut]
            try:
                finish(i, fut.result())
            except BrokenProcessPool:
                broken.append(i)  # a worker died; which point killed it is not known yet
    # A dead worker breaks the whole pool: run each affected point alone so that only
    # the point that kills its process is reported failed and the others are kept.
    for i in sorted(broken):
        with ProcessPoolExecutor(max_workers=1) as pool:
            try:
                finish(i, pool.submit(run_point, job, scenario, points[i]).result())
            except BrokenProcessPool as exc:
                finish(i, _failure(f"worker process died: {exc}"))


def _failure(msg: str) -> dict:
    return {"ok": False, "metrics": {}, "error": msg, "wall_s": 0.0}


def _run_dask(scenario, points, job, address, client, finish) -> int:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise SweepError(f"--dask needs the distributed package: {exc}") from exc
    own = client is None
    if own:
        try:
            client = Client(address, timeout="10s")
        except Exception as exc:
            raise SweepError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        futs = client.map(
            run_point, [job] * len(points), [scenario] * len(points), points, pure=False
        )
        index = {f.key: i for i, f in enumerate(futs)}
        for fut in as_completed(futs):
            i = index[fut.key]
            if fut.status == "finished":
                finish(i, fut.result())
            else:
                exc = fut.exception()
                finish(i, _failure(f"worker failed: {type(exc).__name__}: {exc}"))
    finally:
        if own:
            client.close()
    return n_workers


def print_progress(done: int, total: int) -> None:
    """Progress on stderr: one line updated in place on a terminal, a line a run otherwise."""
    if sys.stderr.isatty():
        end = "\n" if done == total else ""
        print(f"\rsweep: {done}/{total} runs", end=end, file=sys.stderr, flush=True)
    else:
        print(f"sweep: {done}/{total} runs", file=sys.stderr, flush=True)
