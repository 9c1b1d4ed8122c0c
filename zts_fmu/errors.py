"""Exceptions of zts: every bad-input error derives from ZtsError and a matching built-in."""

__all__ = [
    "ZtsError",
    "ShaperError",
    "ProfileError",
    "PathError",
    "KinematicsError",
    "ZtdError",
]


class ZtsError(Exception):
    """Base of every error zts raises for bad input or an impossible request.

    The command line turns these into a one-line message and exit status 2.
    """


class ShaperError(ZtsError, ValueError):
    """An input shaper or its specification is invalid or infeasible."""


class ProfileError(ZtsError, ValueError):
    """A motion profile or its limits are invalid."""


class PathError(ZtsError, ValueError):
    """A Cartesian path is invalid (zero length, bad radius, non-finite point)."""


class KinematicsError(ZtsError, RuntimeError):
    """Inverse kinematics failed: unreachable pose, no convergence, or a joint limit."""


class ZtdError(ZtsError, ValueError):
    """A zero-time-delay parameter is invalid (t_acc, step, rule)."""
