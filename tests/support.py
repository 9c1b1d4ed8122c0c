"""Helpers the test files share (plain functions and constants; fixtures are in conftest.py)."""

from __future__ import annotations

import os

import numpy as np

from zts_fmu.shaping.shaper import PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, Shaper

__all__ = ["PAPER_SI", "assert_max_error"]

PAPER_SI = Shaper(PAPER_SI_AMPLITUDES, PAPER_SI_TIMES, name="si")
"""The seed paper's SI shaper (section IV-B: 4.5 Hz, zeta 0.05, +-20 %, 15 %, 3 impulses)."""


def assert_max_error(got, want, what: str, tol: float = 1e-12, *, relative: bool = False) -> float:
    """Assert max |got - want| <= tol (times max(1, max |want|) if relative); return it.

    The message names what was compared, the error, the bound and where the largest error is.
    """
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    bound = tol * max(1.0, float(np.max(np.abs(want)))) if relative and want.size else tol
    diff = np.abs(got - want)
    if diff.size == 0:
        return 0.0
    err = float(np.max(diff))
    at = np.unravel_index(int(np.argmax(diff)), diff.shape) if diff.ndim else ()
    assert err <= bound, f"{what}: max error {err:.3e} > {bound:.3e} (at index {tuple(at)})"
    return err


def completed(res):
    """A master's RunResult that ran to its end: fails the test naming the block failure."""
    assert res.error is None, f"the run stopped: {res.error}"
    return res


CASES_SCALE_VARIABLE = "ZTS_CASES_SCALE"
"""The one place the seeded case counts come from: every seeded random test (and every
hypothesis property) runs ``cases(n)`` cases, n its full count as written in the test.
``ZTS_CASES_SCALE=10 pytest`` runs ten times as many; the default, 1, is the full count,
which CI runs."""


def cases_scale() -> float:
    """The scale of every seeded case count (``$ZTS_CASES_SCALE``, default 1)."""
    text = os.environ.get(CASES_SCALE_VARIABLE, "1")
    try:
        scale = float(text)
    except ValueError:
        raise ValueError(f"{CASES_SCALE_VARIABLE} = {text!r}: it must be a number > 0") from None
    if not scale > 0:
        raise ValueError(f"{CASES_SCALE_VARIABLE} = {text!r}: it must be a number > 0")
    return scale


def cases(full: int) -> int:
    """The number of seeded cases to run of a test whose full count is ``full`` (at least 1)."""
    return max(1, round(full * cases_scale()))


def refused_by_master(block, h):
    """The master's refusal, at compile, of ``block`` run at step ``h`` (its message)."""
    from cosim.engine.master import Master, WiringError

    m = Master(h)
    m.add(block)
    try:
        m.compile()
    except WiringError as exc:
        return str(exc)
    raise AssertionError(f"a master at h = {h} accepted block {block.name!r}")
