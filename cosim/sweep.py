"""Parameter sweeps: many co-simulations on a local process pool, or on a Dask cluster.

A sweep varies ``section.key`` values of a scenario over a grid (``KEY=LO:HI:N``, the
Cartesian product of all axes), runs a job on every point, and collects one row of
scalar results per point. A point whose job fails (it raises, or its worker dies) is
reported with its parameters and its error; the other points are kept. Results go to
CSV and npz tables and a heat map over the first two axes.

A sweep given a :class:`SweepStore` (the command line always gives one: its output folder)
appends every finished point to ``points.jsonl`` as it finishes, so an interrupted sweep
keeps its work and a resumed one (``zts sweep --resume DIR``) runs only the points that are
missing. Sizes are bounded before anything runs: at most MAX_POINTS points and
``max_workers()`` local processes.

Dask: the scheduler and its workers run whatever pickles a client sends them, and a client
unpickles what they send back, so a cluster is trusted like the local machine. Give TLS
certificates (``security=distributed.Security(...)``, or dask's ``distributed.comm.tls``
configuration) for a cluster on a network; a plain ``tcp://`` peer is first checked to
speak the Dask protocol within a timeout.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import math
import os
import socket
import struct
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.engine.interrupts import worker_pool
from cosim.experiment.scenario import Scenario, ScenarioError, _split_key
from cosim.output import strict_json
from cosim.output.figures.sweep import heatmap as draw_heatmap
from zts_fmu.checks import parse_json, read_json
from zts_fmu.errors import ZtsError

if TYPE_CHECKING:
    from distributed import Client, Security

__all__ = [
    "MAX_POINTS",
    "SweepAxis",
    "SweepError",
    "SweepResult",
    "SweepStore",
    "parse_vary",
    "grid_points",
    "check_sweep",
    "max_workers",
    "probe_dask_scheduler",
    "run_sweep",
    "run_point",
]

MAX_POINTS = 100_000  # a co-simulation a point: beyond this a grid is a mistake, not a plan
DASK_PROBE_TIMEOUT_S = 10.0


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
    """Every combination of axis values, the last axis varying fastest.

    Raises
    ------
    SweepError
        A key varied twice, or more than MAX_POINTS points (checked before any is built).
    """
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise SweepError(f"a key is varied twice: {keys}")
    n = math.prod(len(a.values) for a in axes)
    if n > MAX_POINTS:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        raise SweepError(
            f"the grid has {sizes} = {n} points, more than {MAX_POINTS}: "
            "sweep fewer values or split the sweep"
        )
    return [
        dict(zip(keys, combo, strict=True))
        for combo in itertools.product(*(a.values for a in axes))
    ]


def max_workers() -> int:
    """Most local worker processes a sweep takes: 4 per CPU (more only adds memory)."""
    return 4 * (os.cpu_count() or 1)


def check_sweep(
    scenario: Scenario,
    axes: Sequence[SweepAxis],
    *,
    workers: int | None = None,
    dask_address: str | None = None,
    dask_client: Client | None = None,
) -> list[dict[str, float]]:
    """Every check a sweep makes before it runs anything; returns the grid points.

    Raises
    ------
    SweepError, ScenarioError
        No axis, too many points, a point's value out of range (naming the key), a bad
        worker count, or workers given together with Dask.
    """
    axes = list(axes)
    if not axes:
        raise SweepError("a sweep needs at least one --vary KEY=LO:HI:N")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise SweepError(f"workers = {workers!r}: it must be an integer >= 1")
    if workers is not None and workers > max_workers():
        raise SweepError(
            f"workers = {workers}: more than {max_workers()} (4 per CPU on this machine) "
            "only adds memory, not speed"
        )
    if workers is not None and (dask_address is not None or dask_client is not None):
        raise SweepError("workers and a Dask cluster exclude each other: the cluster has its own")
    points = grid_points(axes)
    for p in points:  # a bad value fails here, before any run, naming the key
        scenario.replace(p)
    return points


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
        np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy's stub reads **kw as allow_pickle

    def heatmap(self, path: str | os.PathLike, metric: str, *, title: str | None = None) -> None:
        """A PNG of one metric over the first two axes (a line over one axis); failed = grey."""
        draw_heatmap(path, self.axes, self.column(metric), metric,
                title or f"{metric} over the sweep ({len(self.rows)} runs)")  # fmt: skip


class SweepStore:
    """A sweep's folder: its specification and every finished point, one JSON line each.

    ``spec.json`` holds what is needed to run the same sweep again (the scenario text and
    the command's options); ``points.jsonl`` gets one strict-JSON line per finished point,
    flushed to disk as the point finishes. A line cut short by an interrupt is ignored.
    """

    SPEC = "spec.json"
    POINTS = "points.jsonl"

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = os.fspath(folder)

    @classmethod
    def create(cls, folder: str | os.PathLike, spec: Mapping[str, Any]) -> SweepStore:
        """A new store in ``folder`` (created), replacing any points it held."""
        store = cls(folder)
        os.makedirs(store.folder, exist_ok=True)
        tmp = os.path.join(store.folder, f".{cls.SPEC}.{os.getpid()}")
        strict_json.dump_file(dict(spec), tmp, indent=1)
        os.replace(tmp, os.path.join(store.folder, cls.SPEC))
        with open(os.path.join(store.folder, cls.POINTS), "w", encoding="utf-8"):
            pass
        return store

    SPEC_TYPES: dict[str, tuple[type, ...]] = {
        "scenario_text": (str,),
        "scenario_source": (str,),
        "scenario_dir": (str, type(None)),
        "vary": (list,),
        "variants": (str,),
        "metric": (str, type(None)),
        "points": (int,),
        "fixed_shaper": (bool,),
    }
    """spec.json's fields and their JSON types (checked on --resume)."""

    @classmethod
    def open(cls, folder: str | os.PathLike) -> tuple[SweepStore, dict]:
        """The store in ``folder`` and its specification (SweepError if there is none)."""
        store = cls(folder)
        path = os.path.join(store.folder, cls.SPEC)
        where = f"--resume {store.folder!r}: {cls.SPEC}"
        try:  # guarded for depth, size and number length; then every field's type
            spec = read_json(path, where, SweepError)
        except FileNotFoundError:
            raise SweepError(
                f"--resume {store.folder!r}: no {cls.SPEC} there, not a sweep folder"
            ) from None
        except OSError as exc:
            raise SweepError(f"{where} is unreadable: {exc.strerror or exc}") from None
        if not isinstance(spec, dict):
            raise SweepError(f"{where} is not a JSON object")
        for key, types in cls.SPEC_TYPES.items():
            if key in spec and not isinstance(spec[key], types):
                raise SweepError(
                    f"{where}: {key!r} is a {type(spec[key]).__name__}, expected "
                    + " or ".join(t.__name__ for t in types)
                )
        if not all(isinstance(v, str) for v in spec.get("vary", [])):
            raise SweepError(f"{where}: 'vary' must be a list of KEY=LO:HI:N strings")
        return store, spec

    def finished(self, points: Sequence[Mapping[str, float]]) -> dict[int, dict]:
        """Finished points by grid index; each is checked to belong to ``points``."""
        out: dict[int, dict] = {}
        path = os.path.join(self.folder, self.POINTS)
        if not os.path.exists(path):
            return out
        with open(path, encoding="utf-8", errors="replace") as f:
            for n, line in enumerate(f, 1):
                try:  # guarded like every JSON zts reads (depth, number length)
                    row = parse_json(line, f"{path}: line {n}")
                    i = row["index"]
                    ok = isinstance(i, int) and 0 <= i < len(points)
                except (ValueError, KeyError, TypeError):
                    continue  # the line an interrupt cut short
                if not ok or row.get("params") != dict(points[i]):
                    raise SweepError(
                        f"{path}: line {n} is point {row.get('params')!r}, which is not "
                        f"point {i} of this sweep's grid"
                    )
                kept = {k: row.get(k) for k in ("ok", "metrics", "error", "wall_s")}
                if not isinstance(kept["ok"], bool) or not isinstance(
                    kept["metrics"], dict | type(None)
                ):
                    raise SweepError(f"{path}: line {n} is not a point zts recorded")
                out[i] = kept
        return out

    def append(self, index: int, params: Mapping[str, float], result: Mapping) -> None:
        """Record one finished point (flushed and synced: an interrupt cannot lose it)."""
        line = strict_json.dumps({"index": index, "params": dict(params), **result})
        with open(os.path.join(self.folder, self.POINTS), "a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())


def run_sweep(
    scenario: Scenario,
    axes: Sequence[SweepAxis],
    job: Callable[[Scenario], Mapping[str, float]],
    *,
    workers: int | None = None,
    dask_address: str | None = None,
    dask_client: Client | None = None,
    dask_security: Security | None = None,
    progress: Callable[[int, int], None] | None = None,
    store: SweepStore | None = None,
) -> SweepResult:
    """Run ``job`` on every grid point of ``axes`` over ``scenario``.

    Parameters
    ----------
    scenario : the base scenario
    axes : the varied keys (every point is checked before anything runs)
    job : picklable callable(Scenario) -> mapping of scalar results
    workers : int in [1, max_workers()], local processes (default: CPU count, at most one
        per point); 1 runs in this process. Not with Dask.
    dask_address : str, scheduler address (``tcp://host:8786``, ``tls://...``): run there
    dask_client : a distributed.Client to use instead of connecting to an address
    dask_security : a distributed.Security (TLS) for ``dask_address``; default: dask's
        configuration
    progress : callable(done, total), called as points finish
    store : where finished points are recorded; points it already holds are not run again

    Returns
    -------
    SweepResult
        Rows in grid order, failed points included with their error.
    """
    axes = list(axes)
    points = check_sweep(
        scenario, axes, workers=workers, dask_address=dask_address, dask_client=dask_client
    )
    t0 = time.perf_counter()
    results: list[dict | None] = [None] * len(points)
    done = 0
    if store is not None:
        for i, r in store.finished(points).items():
            results[i] = r
            done += 1
    todo = [i for i, r in enumerate(results) if r is None]

    def finish(i: int, res: dict[str, Any]) -> None:
        nonlocal done
        results[i] = res
        done += 1
        if store is not None:
            store.append(i, points[i], res)
        if progress is not None:
            progress(done, len(points))

    if dask_client is not None or dask_address is not None:
        backend = "dask"
        n_workers = _run_dask(
            scenario, points, todo, job, dask_address, dask_client, dask_security, finish
        )
    elif workers == 1:
        backend, n_workers = "serial", 1
        for i in todo:
            finish(i, run_point(job, scenario, points[i]))
    else:
        backend = "process"
        n_workers = min(workers or os.cpu_count() or 1, max(1, len(todo)))
        if todo:
            _run_pool(scenario, points, todo, job, n_workers, finish)
    rows = []
    for p, res in zip(points, results, strict=True):
        rows.append({"params": p, **(res or _failure("no result"))})
    return SweepResult(axes, points, rows, time.perf_counter() - t0, n_workers, backend)


def _run_pool(scenario, points, todo, job, n_workers, finish) -> None:
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    broken: list[int] = []
    with worker_pool(n_workers) as pool:
        futs = {pool.submit(run_point, job, scenario, points[i]): i for i in todo}
        for fut in as_completed(futs):
            i = futs[fut]
            try:
                finish(i, fut.result())
            except BrokenProcessPool:
                broken.append(i)  # a worker died; which point killed it is not known yet
    # A dead worker breaks the whole pool: run each affected point alone so that only
    # the point that kills its process is reported failed and the others are kept.
    for i in sorted(broken):
        with worker_pool(1) as pool:
            try:
                finish(i, pool.submit(run_point, job, scenario, points[i]).result())
            except BrokenProcessPool as exc:
                finish(i, _failure(f"worker process died: {exc}"))


def _failure(msg: str) -> dict:
    return {"ok": False, "metrics": {}, "error": msg, "wall_s": 0.0}


def probe_dask_scheduler(address: str, timeout_s: float = DASK_PROBE_TIMEOUT_S) -> None:
    """Check that a plain-TCP peer greets like a Dask scheduler before a client trusts it.

    The scheduler writes its handshake (a length-prefixed msgpack frame) on connection; a
    peer that stays silent past ``timeout_s``, announces an absurd length or sends
    something else is refused. Without this, distributed allocates whatever length the
    first eight bytes claim. ``tls://`` peers are checked by the TLS handshake instead.

    Raises
    ------
    SweepError
        The peer cannot be reached or does not speak the protocol, naming the address.
    """
    from distributed.comm.utils import from_frames
    from distributed.protocol.utils import unpack_frames

    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, sep, port_text = rest.rpartition(":")
    if not sep or not port_text.isdigit():
        raise SweepError(f"--dask {address!r}: expected tcp://HOST:PORT or tls://HOST:PORT")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout_s

    def read(sock: socket.socket, n: int) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            sock.settimeout(max(0.01, deadline - time.monotonic()))
            chunk = sock.recv(n - len(buf))
            if not chunk:
                raise SweepError(f"--dask {address!r}: the peer closed the connection")
            buf += chunk
        return bytes(buf)

    import asyncio

    try:
        with socket.create_connection((host, int(port_text)), timeout=timeout_s) as sock:
            (n,) = struct.unpack("<Q", read(sock, 8))
            if not 8 <= n <= 1 << 16:  # a handshake is tens of bytes
                raise SweepError(
                    f"--dask {address!r}: the peer does not speak the Dask protocol "
                    f"(its first message claims {n} bytes)"
                )
            frames, _ = unpack_frames(read(sock, n), partial=True)
            hello = asyncio.run(from_frames(frames, deserialize=False))  # msgpack, no pickle
    except SweepError:
        raise
    except TimeoutError:
        raise SweepError(
            f"--dask {address!r}: no Dask greeting within {timeout_s:g} s; is it a scheduler?"
        ) from None
    except OSError as exc:
        raise SweepError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
    except Exception as exc:  # garbage that msgpack or the frame parser rejects
        raise SweepError(
            f"--dask {address!r}: the peer does not speak the Dask protocol ({exc})"
        ) from None
    if not isinstance(hello, dict) or "pickle-protocol" not in hello:
        raise SweepError(f"--dask {address!r}: the peer does not speak the Dask protocol")


def _run_dask(scenario, points, todo, job, address, client, security, finish) -> int:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise SweepError(f"--dask needs the distributed package: {exc}") from exc
    own = client is None
    if own:
        if security is None or not getattr(security, "require_encryption", False):
            probe_dask_scheduler(address)
        try:
            client = Client(address, timeout="10s", security=security)
        except Exception as exc:
            raise SweepError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    futs = []
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        futs = client.map(
            run_point,
            [job] * len(todo),
            [scenario] * len(todo),
            [points[i] for i in todo],
            pure=False,
        )
        index = {f.key: i for i, f in zip(todo, futs, strict=True)}
        for fut in as_completed(futs):
            i = index[fut.key]
            if fut.status == "finished":
                finish(i, fut.result())
            else:
                err = fut.exception()
                finish(i, _failure(f"worker failed: {type(err).__name__}: {err}"))
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futs)  # an interrupt stops the cluster's work too
        raise
    finally:
        if own:
            client.close()
    return n_workers


def print_progress(done: int, total: int) -> None:
    """Progress on stderr: the points done in the bar's title while a bar is drawn
    (cosim.engine.progress: it counts the steps of the points in flight), else a line a run."""
    from cosim.engine.progress import describe

    if not describe(f"zts sweep: {done}/{total} runs"):
        print(f"sweep: {done}/{total} runs", file=sys.stderr, flush=True)
