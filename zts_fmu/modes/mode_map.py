"""A mode map: identified modes per joint over poses, and f(q), zeta(q) between them.

The paper measures that the modes move with the pose (Fig. 8); a map keeps them. Each
point holds a TCP position, its joint pose q and one identified mode per joint (frequency,
damping and their one-sigma uncertainties, paper eq. 14-16), and optionally the mode of
the TCP's own vibration after a move along x, y and z (what a move in that direction
leaves behind, the mode a shaper for that move must cancel) with its amplitude (the peak
of the fitted vibration at the start of the fit window, [m]: which direction's mode
carries the TCP's vibration on a path). Between points the map
interpolates linearly:

- points on a regular grid over a box (``zts modes map --simulate``): trilinear over the
  grid axes of the box that have more than one point;
- any other set of poses (one measured trace each): linear on a Delaunay triangulation of
  the positions (barycentric weights), over the axes along which the poses spread by more
  than 1 mm (measured poses closer than that along an axis lie in one plane).

It refuses to extrapolate: a position outside the box (grid) or outside the convex hull
of the poses (triangulation) raises ``ModeMapError`` naming the position and the box, and
so does a query whose neighbouring points have no identified mode for the joint.

JSON schema (``MODE_MAP_SCHEMA``)::

    {"schema": "zts-mode-map/1",
     "source": "simulate" | "traces",
     "box": [x0, x1, y0, y1, z0, z1] | null,         # [m]
     "grid": {"x": [...], "y": [...], "z": [...]} | null,   # axes [m], points in x-major
     "interpolation": "trilinear" | "delaunay",
     "rotation": [9 floats],                          # tool orientation, row major
     "points": [{"position": [x, y, z], "q": [6 floats],
                 "modes": [{"joint", "freq_hz", "zeta", "freq_std_hz", "zeta_std",
                            ...Mode.as_json()}],
                 "tcp_modes": {"x" | "y" | "z": {"freq_hz", "zeta",      # optional
                                                 "amplitude_m"}}}],   # optional
     "check": {...}}                                  # optional: against linearised modes
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import ZtsError

__all__ = [
    "ModeMap",
    "ModeMapError",
    "MODE_MAP_SCHEMA",
    "grid_axes",
]

MODE_MAP_SCHEMA = "zts-mode-map/1"
BOX_TOL_M = 1e-9  # positions this close outside the box count as on it (round-off)
SPAN_TOL_M = 1e-3  # measured poses spread less than this along an axis lie in one plane


class ModeMapError(ZtsError, ValueError):
    """A mode map is malformed, or a query lies where the map does not answer."""


def grid_axes(box: Sequence[float], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N points per axis over box (x0, x1, y0, y1, z0, z1); a flat axis gets one point."""
    box = _check_box(box)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= 50:
        raise ModeMapError(f"grid N = {n!r}: it must be a whole number in 2..50")
    axes = []
    for lo, hi in zip(box[0::2], box[1::2], strict=True):
        axes.append(np.array([lo]) if hi == lo else np.linspace(lo, hi, int(n)))
    x, y, z = axes
    return x, y, z


def _check_box(box: Sequence[float]) -> list[float]:
    try:
        b = [float(v) for v in box]
    except (TypeError, ValueError):
        raise ModeMapError(f"box {box!r}: it must be six numbers X0 X1 Y0 Y1 Z0 Z1") from None
    if len(b) != 6 or not all(math.isfinite(v) for v in b):
        raise ModeMapError(f"box {box!r}: it must be six finite numbers X0 X1 Y0 Y1 Z0 Z1")
    for name, lo, hi in zip("xyz", b[0::2], b[1::2], strict=True):
        if hi < lo:
            raise ModeMapError(f"box {name}: {name}0 = {lo!r} exceeds {name}1 = {hi!r}")
    return b


@dataclass
class ModeMap:
    """Identified modes over poses, with linear interpolation between them (module doc).

    positions : (P, 3) TCP positions [m]
    q : (P, nq) joint poses [rad]
    freq_hz, zeta, freq_std_hz, zeta_std : (P, nj) per point and joint; NaN where no mode
    box, grid : the box and grid axes for a grid map (None for a set of poses)
    """

    positions: np.ndarray
    q: np.ndarray
    freq_hz: np.ndarray
    zeta: np.ndarray
    freq_std_hz: np.ndarray
    zeta_std: np.ndarray
    source: str = "simulate"
    box: list[float] | None = None
    grid: tuple[np.ndarray, ...] | None = None
    rotation: np.ndarray | None = None
    modes_json: list[list[dict]] = field(default_factory=list)
    check: dict | None = None
    tcp_freq_hz: np.ndarray | None = None
    tcp_zeta: np.ndarray | None = None
    tcp_amplitude_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=float).reshape(-1, 3)
        P = self.positions.shape[0]
        if P == 0:
            raise ModeMapError("a mode map needs at least one pose")
        for name in ("freq_hz", "zeta", "freq_std_hz", "zeta_std"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape[0] != P:
                raise ModeMapError(f"{name} must be (poses, joints) = ({P}, nj), got {arr.shape}")
            setattr(self, name, arr)
        self.q = np.asarray(self.q, dtype=float).reshape(P, -1)
        for name in ("tcp_freq_hz", "tcp_zeta", "tcp_amplitude_m"):
            arr = getattr(self, name)
            if arr is not None:
                arr = np.asarray(arr, dtype=float)
                if arr.shape != (P, 3):
                    raise ModeMapError(f"{name} must be (poses, 3) = ({P}, 3), got {arr.shape}")
                setattr(self, name, arr)
        if self.grid is not None:
            self.grid = tuple(np.asarray(a, dtype=float) for a in self.grid)
            sizes = [a.size for a in self.grid]
            if int(np.prod(sizes)) != P:
                raise ModeMapError(f"grid {sizes} holds {int(np.prod(sizes))} points, not {P}")
            self.interpolation = "trilinear"
            self._live = [i for i, a in enumerate(self.grid) if a.size > 1]
        else:
            self.interpolation = "delaunay"
            spread = np.ptp(self.positions, axis=0)
            self._live = [i for i in range(3) if spread[i] > SPAN_TOL_M]
            self._tri: Any = None  # scipy's Delaunay, "1d" (one live axis) or None
            if len(self._live) >= 1 and P > len(self._live):
                from scipy.spatial import Delaunay, QhullError

                pts = self.positions[:, self._live]
                if len(self._live) == 1:
                    self._tri = "1d"
                else:
                    try:
                        self._tri = Delaunay(pts)
                    except QhullError as exc:
                        raise ModeMapError(
                            f"the {P} poses span no {len(self._live)}-d region to interpolate "
                            f"over ({str(exc).splitlines()[0]})"
                        ) from None

    @property
    def n_joints(self) -> int:
        return self.freq_hz.shape[1]

    # ---- queries ------------------------------------------------------------------------
    def _weights(self, position: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the points and their interpolation weights at ``position``."""
        x = np.asarray(position, dtype=float).reshape(3)
        if not np.all(np.isfinite(x)):
            raise ModeMapError(f"position {x.tolist()} is not finite")
        if self.grid is not None:
            return self._grid_weights(x, self.grid)
        return self._scatter_weights(x)

    def _grid_weights(
        self, x: np.ndarray, grid: tuple[np.ndarray, ...]
    ) -> tuple[np.ndarray, np.ndarray]:
        sizes = [a.size for a in grid]
        per_axis: list[tuple[tuple[int, float], ...]] = []
        for ax, a in enumerate(grid):
            lo, hi = a[0], a[-1]
            if not (lo - BOX_TOL_M <= x[ax] <= hi + BOX_TOL_M):
                raise ModeMapError(
                    f"position {x.tolist()} is outside the map's box {self.box_text()}: "
                    "the map does not extrapolate"
                )
            if a.size == 1:
                per_axis.append(((0, 1.0),))
                continue
            v = min(max(x[ax], lo), hi)
            i = int(np.clip(np.searchsorted(a, v, side="right") - 1, 0, a.size - 2))
            u = (v - a[i]) / (a[i + 1] - a[i])
            per_axis.append(((i, 1.0 - u), (i + 1, u)))
        idx, w = [], []
        for ix, wx in per_axis[0]:
            for iy, wy in per_axis[1]:
                for iz, wz in per_axis[2]:
                    ww = wx * wy * wz
                    if ww > 0.0:
                        idx.append((ix * sizes[1] + iy) * sizes[2] + iz)
                        w.append(ww)
        return np.array(idx, dtype=int), np.array(w)

    def _scatter_weights(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        P = self.positions.shape[0]
        off = [i for i in range(3) if i not in self._live]
        ref = self.positions[0]
        if any(abs(x[i] - ref[i]) > SPAN_TOL_M for i in off) or (
            P == 1 and np.any(np.abs(x - ref) > SPAN_TOL_M)
        ):
            raise ModeMapError(
                f"position {x.tolist()} is off the poses' span {self.box_text()}: "
                "the map does not extrapolate"
            )
        if P == 1 or not self._live:
            return np.array([0]), np.array([1.0])
        if self._tri is None:
            raise ModeMapError("too few poses to interpolate between them")
        xs = x[self._live]
        if self._tri == "1d":
            a = self.positions[:, self._live[0]]
            order = np.argsort(a)
            a = a[order]
            v = xs[0]
            if not (a[0] - BOX_TOL_M <= v <= a[-1] + BOX_TOL_M):
                raise ModeMapError(
                    f"position {x.tolist()} is outside the poses' span {self.box_text()}: "
                    "the map does not extrapolate"
                )
            i = int(np.clip(np.searchsorted(a, v, side="right") - 1, 0, a.size - 2))
            u = min(max((v - a[i]) / (a[i + 1] - a[i]), 0.0), 1.0)
            return order[[i, i + 1]], np.array([1.0 - u, u])
        simplex = int(self._tri.find_simplex(xs, tol=1e-9))
        if simplex < 0:
            raise ModeMapError(
                f"position {x.tolist()} is outside the convex hull of the map's poses "
                f"(span {self.box_text()}): the map does not extrapolate"
            )
        t = self._tri.transform[simplex]
        b = t[:-1] @ (xs - t[-1])
        return self._tri.simplices[simplex], np.append(b, 1.0 - b.sum())

    def mode_at(
        self, position: ArrayLike, joint: int, *, min_weight: float = 1.0
    ) -> tuple[float, float]:
        """(freq_hz, zeta) of ``joint`` (1-based) at a TCP position, interpolated linearly.

        min_weight : float in (0, 1]: neighbouring points without an identified mode are
            left out and the others' weights renormalised, as long as those with a mode
            carry at least this share of the weight (1: every neighbour needs a mode).

        Raises
        ------
        ModeMapError
            Outside the box / hull, a bad joint, or a neighbouring point without a mode.
        """
        if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)):
            raise ModeMapError(f"joint {joint!r}: it must be a whole number")
        if not 1 <= joint <= self.n_joints:
            raise ModeMapError(f"joint {joint} is outside 1..{self.n_joints}")
        return self._interpolate(self.freq_hz[:, joint - 1], self.zeta[:, joint - 1], position,
                                 f"joint {joint}", min_weight)  # fmt: skip

    def tcp_mode_at(
        self, position: ArrayLike, axis: str, *, min_weight: float = 1.0
    ) -> tuple[float, float]:
        """(freq_hz, zeta) of the TCP's own vibration along ``axis`` ("x", "y" or "z") after
        a move along it, interpolated linearly (ModeMapError as ``mode_at``)."""
        if self.tcp_freq_hz is None:
            raise ModeMapError("this map holds no TCP modes (it was built from traces)")
        assert self.tcp_zeta is not None  # given with tcp_freq_hz
        if axis not in ("x", "y", "z"):
            raise ModeMapError(f"axis {axis!r} is not 'x', 'y' or 'z'")
        i = "xyz".index(axis)
        return self._interpolate(self.tcp_freq_hz[:, i], self.tcp_zeta[:, i], position,
                                 f"the TCP along {axis}", min_weight)  # fmt: skip

    def tcp_amplitude_at(
        self, position: ArrayLike, axis: str, *, min_weight: float = 1.0
    ) -> float:
        """Amplitude [m] of the TCP's vibration along ``axis`` after a move along it, with
        its mode interpolated linearly (ModeMapError as ``tcp_mode_at``, and for a map
        without amplitudes)."""
        amp = self.tcp_amplitude_m
        if amp is None:
            raise ModeMapError("this map holds no TCP vibration amplitudes")
        if axis not in ("x", "y", "z"):
            raise ModeMapError(f"axis {axis!r} is not 'x', 'y' or 'z'")
        i = "xyz".index(axis)
        # the amplitude interpolates as a mode's frequency does (the zeta column is unused)
        a, _ = self._interpolate(amp[:, i], amp[:, i], position, f"the TCP along {axis}",
                                 min_weight)  # fmt: skip
        return a

    def _interpolate(
        self,
        f_all: np.ndarray,
        z_all: np.ndarray,
        position: ArrayLike,
        what: str,
        min_weight: float = 1.0,
    ) -> tuple[float, float]:
        if not (0.0 < min_weight <= 1.0):
            raise ModeMapError(f"min_weight = {min_weight!r}: it must be in (0, 1]")
        idx, w = self._weights(position)
        f = f_all[idx]
        z = z_all[idx]
        ok = np.isfinite(f) & np.isfinite(z)
        if not ok.all():
            share = float(w[ok].sum())
            if share < min_weight * (1.0 - 1e-12) or not ok.any():
                bad = self.positions[idx[~ok]].tolist()
                raise ModeMapError(
                    f"{what} has no identified mode at the map points {bad} next to "
                    f"position {np.asarray(position, dtype=float).tolist()}"
                )
            w = w[ok] / share
            f, z = f[ok], z[ok]
        return float(w @ f), float(w @ z)

    def box_text(self) -> str:
        lo = self.positions.min(axis=0) if self.box is None else np.array(self.box[0::2])
        hi = self.positions.max(axis=0) if self.box is None else np.array(self.box[1::2])
        return "x [{:g}, {:g}] y [{:g}, {:g}] z [{:g}, {:g}] m".format(
            *np.ravel(np.c_[lo, hi])
        )

    # ---- file ---------------------------------------------------------------------------
    def as_json(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        points = []
        for p in range(self.positions.shape[0]):
            if self.modes_json:
                modes = self.modes_json[p]
            else:
                modes = [
                    {
                        "joint": j + 1,
                        "freq_hz": num(self.freq_hz[p, j]),
                        "zeta": num(self.zeta[p, j]),
                        "freq_std_hz": num(self.freq_std_hz[p, j]),
                        "zeta_std": num(self.zeta_std[p, j]),
                    }
                    for j in range(self.n_joints)
                ]
            point = {"position": self.positions[p].tolist(), "q": self.q[p].tolist(),
                     "modes": modes}  # fmt: skip
            if self.tcp_freq_hz is not None:
                assert self.tcp_zeta is not None  # given with tcp_freq_hz
                point["tcp_modes"] = {
                    a: {"freq_hz": num(self.tcp_freq_hz[p, i]), "zeta": num(self.tcp_zeta[p, i])}
                    for i, a in enumerate("xyz")
                }
                if self.tcp_amplitude_m is not None:
                    for i, a in enumerate("xyz"):
                        point["tcp_modes"][a]["amplitude_m"] = num(self.tcp_amplitude_m[p, i])
            points.append(point)
        return {
            "schema": MODE_MAP_SCHEMA,
            "source": self.source,
            "box": self.box,
            "grid": None
            if self.grid is None
            else {k: a.tolist() for k, a in zip("xyz", self.grid, strict=True)},
            "interpolation": self.interpolation,
            "rotation": None if self.rotation is None else np.ravel(self.rotation).tolist(),
            "points": points,
            "check": self.check,
        }

    def save(self, path: str) -> None:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.as_json(), fh, indent=1, allow_nan=False)
            fh.write("\n")

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str = "mode map") -> ModeMap:
        """Read the JSON object of ``as_json``; ModeMapError names what is wrong."""
        if not isinstance(data, dict) or data.get("schema") != MODE_MAP_SCHEMA:
            got = data.get("schema") if isinstance(data, dict) else type(data).__name__
            raise ModeMapError(f"{where}: schema {got!r} is not {MODE_MAP_SCHEMA!r}")
        points = data.get("points")
        if not isinstance(points, list) or not points:
            raise ModeMapError(f"{where}: 'points' must be a non-empty list")
        try:
            pos = np.array([p["position"] for p in points], dtype=float)
            q = np.array([p["q"] for p in points], dtype=float)
            nj = len(points[0]["modes"])

            def col(key: str) -> np.ndarray:
                out = np.full((len(points), nj), np.nan)
                for i, p in enumerate(points):
                    if len(p["modes"]) != nj:
                        raise ModeMapError(f"{where}: point {i} has {len(p['modes'])} modes")
                    for m in p["modes"]:
                        v = m.get(key)
                        out[i, int(m["joint"]) - 1] = np.nan if v is None else float(v)
                return out

            tcp_f = tcp_z = tcp_a = None
            if all("tcp_modes" in p for p in points):

                def tcp_col(key: str) -> np.ndarray:
                    return np.array(
                        [[np.nan if p["tcp_modes"][a].get(key) is None
                          else float(p["tcp_modes"][a][key]) for a in "xyz"] for p in points]
                    )  # fmt: skip

                tcp_f, tcp_z = tcp_col("freq_hz"), tcp_col("zeta")
                if all("amplitude_m" in p["tcp_modes"][a] for p in points for a in "xyz"):
                    tcp_a = tcp_col("amplitude_m")
            grid = data.get("grid")
            axes = None if grid is None else tuple(np.array(grid[k], float) for k in "xyz")
            rot = data.get("rotation")
            return cls(
                positions=pos,
                q=q,
                freq_hz=col("freq_hz"),
                zeta=col("zeta"),
                freq_std_hz=col("freq_std_hz"),
                zeta_std=col("zeta_std"),
                source=str(data.get("source", "")),
                box=None if data.get("box") is None else _check_box(data["box"]),
                grid=axes,
                rotation=None if rot is None else np.array(rot, float).reshape(3, 3),
                modes_json=[p["modes"] for p in points],
                check=data.get("check"),
                tcp_freq_hz=tcp_f,
                tcp_zeta=tcp_z,
                tcp_amplitude_m=tcp_a,
            )
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            if isinstance(exc, ModeMapError):
                raise
            raise ModeMapError(f"{where}: malformed point data ({exc!r})") from None

    @classmethod
    def load(cls, path: str) -> ModeMap:
        from zts_fmu.checks import read_json

        try:  # guarded: depth, size and number length (a hostile file is an error here)
            data = read_json(path, f"mode map {path!r}", ModeMapError)
        except FileNotFoundError:
            raise ModeMapError(f"mode map {path!r} does not exist") from None
        except IsADirectoryError:
            raise ModeMapError(f"mode map {path!r} is a folder, not a file") from None
        return cls.from_json(data, where=f"mode map {path!r}")
