"""Exceptions of the CAN servo mock; each derives from ZtsError and a matching built-in."""

from zts_fmu.errors import ZtsError

__all__ = ["CanConfigError", "FaultSpecError", "BusLoadError", "BringUpError"]


class CanConfigError(ZtsError, ValueError):
    """A bad drive, master or bus parameter (axis count, rate, bitrate, node id, ...)."""


class FaultSpecError(ZtsError, ValueError):
    """A fault specification that does not parse; the message names the bad part."""


class BusLoadError(ZtsError, RuntimeError):
    """The modelled bus load exceeds 100 % and the caller asked for that to be an error."""


class BringUpError(ZtsError, RuntimeError):
    """A drive did not reach the requested NMT or CiA 402 state during bring-up."""
