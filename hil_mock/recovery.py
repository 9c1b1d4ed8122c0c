"""The master's fault reaction: quick stop all axes, reset faults, re-enable, hold position.

``Recovery`` keeps the master's mode over a run and what it commands each drive besides
the target: the controlword and the hold position. The modes:

    idle --bring-up--> run --fault--> stopping --all at rest--> resetting
    --all SWITCH ON DISABLED--> enabling --all OPERATION ENABLED--> hold
    (hold and enabling --fault--> stopping; any --release--> released)

In run the drives follow the targets sent; in every other mode they hold. A fault is
anything the master sees go wrong (EMCY, lost feedback or heartbeat, a drive leaving
OPERATION ENABLED): every axis gets quick stop (CiA 402 transition 11) and its hold
position is its demand (position actual + following error, from the TPDOs). Without
``auto_recover`` the axes stay stopped. The interrupted motion is never resumed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from hil_mock.bringup import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
)
from hil_mock.events import EventLog

__all__ = ["Recovery", "MODES"]

MODES = ("idle", "run", "stopping", "resetting", "enabling", "hold", "released")
_STILL = ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON", "FAULT")


class Recovery:
    """The master's mode, each drive's controlword and hold position, the fault reaction.

    Parameters
    ----------
    ids : list of int, the drives' node ids
    events : EventLog, where the reaction's steps are recorded
    auto_recover : bool, after a stop reset faults and re-enable holding position

    Attributes
    ----------
    mode : str, one of ``MODES``
    controlword : dict node id -> int, the controlword the next RPDO carries
    hold : dict node id -> int, the target [counts] outside run (in run: the last sent)
    """

    def __init__(self, ids: list[int], events: EventLog, auto_recover: bool) -> None:
        self.ids = ids
        self.events = events
        self.auto_recover = auto_recover
        self.mode = "idle"
        self.controlword = {nid: CW_ENABLE for nid in ids}
        self.hold = {nid: 0 for nid in ids}
        self._reset_sent: set[int] = set()

    def stop_all(self, t: float, reason: str, demand: Callable[[int], int]) -> None:
        """A fault at t [s]: quick stop every axis, each held at its ``demand`` [counts]
        (nothing to do unless running, holding or enabling)."""
        if self.mode in ("run", "hold", "enabling"):
            self.events.record(t, 0, "quick_stop", f"all axes: {reason}")
            self.mode = "stopping"
            for nid in self.ids:
                self.controlword[nid] = CW_QUICK_STOP
                self.hold[nid] = demand(nid)

    def release(self) -> None:
        """End of a run: every drive to READY TO SWITCH ON (shutdown)."""
        self.mode = "released"
        for nid in self.ids:
            self.controlword[nid] = CW_SHUTDOWN

    def advance(
        self,
        t: float,
        state: Mapping[int, str],
        reachable: Callable[[int], bool],
        demand: Callable[[int], int],
    ) -> None:
        """One step of the reaction after a cycle at t [s], from the drives' CiA 402
        ``state``, whether each is ``reachable`` (feedback and heartbeat) and its
        ``demand`` [counts]."""
        if self.mode == "stopping":
            if all(reachable(n) and state[n] in _STILL for n in self.ids):
                for nid in self.ids:
                    self.hold[nid] = demand(nid)
                if self.auto_recover:
                    self.mode = "resetting"
                    self.events.record(t, 0, "stopped", "all axes at rest")
        elif self.mode == "resetting":
            faulted = [n for n in self.ids if state[n] == "FAULT"]
            for nid in self.ids:
                if nid in faulted:
                    # bit 7 acts on its rising edge: alternate 0x00 / 0x80 until it takes
                    reset = self.controlword[nid] & CW_FAULT_RESET
                    self.controlword[nid] = CW_DISABLE_VOLTAGE if reset else CW_FAULT_RESET
                    if self.controlword[nid] & CW_FAULT_RESET and nid not in self._reset_sent:
                        self._reset_sent.add(nid)  # the first attempt; retries are silent
                        self.events.record(t, nid, "fault_reset", "controlword bit 7")
                else:
                    self.controlword[nid] = CW_QUICK_STOP
            if not faulted and all(state[n] == "SWITCH ON DISABLED" for n in self.ids):
                self._reset_sent.clear()
                self.mode = "enabling"
                for nid in self.ids:
                    self.hold[nid] = demand(nid)
                    self.controlword[nid] = CW_SHUTDOWN
        elif self.mode == "enabling":
            for nid in self.ids:
                if state[nid] == "READY TO SWITCH ON":
                    self.hold[nid] = demand(nid)
                    self.controlword[nid] = CW_ENABLE
            if all(state[n] == "OPERATION ENABLED" for n in self.ids):
                self.mode = "hold"
                self.events.record(t, 0, "recovered", "all axes enabled, holding position")
