"""The immutable input-shaper value: impulse amplitudes and times (paper eq. 3-4)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from zts_fmu.errors import ShaperError

__all__ = ["Shaper", "ShaperError", "AMPLITUDE_SUM_TOL", "PAPER_SI_AMPLITUDES", "PAPER_SI_TIMES"]

AMPLITUDE_SUM_TOL = 1e-12


class Shaper:
    """A sequence of impulses f(t) = sum_i A_i delta(t - t_i) (paper eq. 3).

    Parameters
    ----------
    amplitudes : sequence of float, sum 1 within 1e-12, each > 0 unless ``allow_negative``
    times : sequence of float [s], t_1 = 0, strictly increasing, finite
    allow_negative : bool, accept negative amplitudes (negative-impulse shapers)
    name : str, a label (the design kind), not used in comparisons

    Raises
    ------
    ShaperError
        Naming the bad value: non-finite, t_1 != 0, times not increasing, amplitudes not
        summing to 1, a non-positive amplitude, or mismatched lengths.

    Examples
    --------
    >>> s = Shaper([0.5, 0.5], [0.0, 0.1])
    >>> s.duration, s.centroid
    (0.1, 0.05)
    """

    __slots__ = ("_a", "_t", "name")

    def __init__(
        self,
        amplitudes: ArrayLike,
        times: ArrayLike,
        *,
        allow_negative: bool = False,
        name: str = "custom",
    ) -> None:
        a = np.array(amplitudes, dtype=float).reshape(-1)
        t = np.array(times, dtype=float).reshape(-1)
        if a.size != t.size:
            raise ShaperError(
                f"shaper has {a.size} amplitudes but {t.size} times: they must pair up"
            )
        if a.size < 1:
            raise ShaperError("shaper needs at least one impulse, got none")
        for label, arr in (("amplitude", a), ("time", t)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = int(bad[0])
                raise ShaperError(
                    f"impulse {i + 1} {label} is {float(arr[i])!r}: it must be finite"
                )
        if t[0] != 0.0:
            raise ShaperError(f"first impulse time t_1 = {float(t[0])!r} s: it must be 0")
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0.0)
        if bad.size:
            i = int(bad[0])
            raise ShaperError(
                f"impulse times must increase strictly: t_{i + 2} = {float(t[i + 1])!r} s "
                f"is not after t_{i + 1} = {float(t[i])!r} s"
            )
        total = math.fsum(a.tolist())
        if abs(total - 1.0) > AMPLITUDE_SUM_TOL:
            raise ShaperError(
                f"amplitudes sum to {total!r}, not 1 (within {AMPLITUDE_SUM_TOL:g}): "
                "a shaper must have unity static gain"
            )
        if not allow_negative:
            bad = np.flatnonzero(a <= 0.0)
            if bad.size:
                i = int(bad[0])
                raise ShaperError(
                    f"impulse {i + 1} amplitude A_{i + 1} = {float(a[i])!r}: it must be > 0 "
                    "(pass allow_negative=True for a negative-impulse shaper)"
                )
        a.setflags(write=False)
        t.setflags(write=False)
        self._a = a
        self._t = t
        self.name = str(name)

    @property
    def amplitudes(self) -> np.ndarray:
        """Impulse amplitudes A_i (read-only array)."""
        return self._a

    @property
    def times(self) -> np.ndarray:
        """Impulse times t_i [s] (read-only array), t_1 = 0."""
        return self._t

    @property
    def n(self) -> int:
        """Number of impulses."""
        return int(self._a.size)

    @property
    def duration(self) -> float:
        """t_n [s]: the delay a conventional shaper adds (paper eq. 7)."""
        return float(self._t[-1])

    @property
    def centroid(self) -> float:
        """Mean delay sum A_i t_i [s]."""
        return float(np.dot(self._a, self._t))

    def convolve(self, other: Shaper) -> Shaper:
        """The product shaper for two modes: every pair of impulses, equal times merged."""
        a = np.multiply.outer(self._a, other._a).ravel()
        t = np.add.outer(self._t, other._t).ravel()
        order = np.argsort(t, kind="stable")
        a, t = a[order], t[order]
        merged_a: list[float] = []
        merged_t: list[float] = []
        for ai, ti in zip(a.tolist(), t.tolist(), strict=True):
            if merged_t and abs(ti - merged_t[-1]) <= 1e-12 * max(1.0, abs(ti)):
                merged_a[-1] += ai
            else:
                merged_a.append(ai)
                merged_t.append(ti)
        merged_a[-1] += 1.0 - math.fsum(merged_a)  # keep the unity gain exact after rounding
        return Shaper(
            merged_a,
            merged_t,
            allow_negative=bool(np.any(self._a < 0) or np.any(other._a < 0)),
            name=f"{self.name}*{other.name}",
        )

    def __mul__(self, other: Shaper) -> Shaper:
        if not isinstance(other, Shaper):
            return NotImplemented
        return self.convolve(other)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Shaper):
            return NotImplemented
        return np.array_equal(self._a, other._a) and np.array_equal(self._t, other._t)

    def __hash__(self) -> int:
        return hash((self._a.tobytes(), self._t.tobytes()))

    def __repr__(self) -> str:
        a = ", ".join(f"{x:.6g}" for x in self._a)
        t = ", ".join(f"{x:.6g}" for x in self._t)
        return f"Shaper(amplitudes=[{a}], times=[{t}], name={self.name!r})"

    def to_dict(self) -> dict:
        """JSON-ready form: kind, amplitudes, times [s], duration [s], centroid [s]."""
        return {
            "kind": self.name,
            "amplitudes": self._a.tolist(),
            "times": self._t.tolist(),
            "duration": self.duration,
            "centroid": self.centroid,
        }


# The seed paper's SI shaper (section IV-B), A_3 re-solved (the paper prints 0.2542, a slip).
PAPER_SI_AMPLITUDES = (0.3369, 0.4069, 0.2562)
PAPER_SI_TIMES = (0.0, 0.0891, 0.1766)
