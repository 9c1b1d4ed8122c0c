"""What the wire model measures of the CSP cycles: SYNC and feedback latency, late cycles.

In virtual time with the wire model (``hil_mock.wire.BusWire``) cycle n covers the bus
period [t_n, t_n + T). Its SYNC is tagged with n when it is queued, and the TPDOs the
drives send while they answer that SYNC with n too; at each tagged frame's end of frame:

- SYNC latency: its end of frame - t_n;
- feedback latency: the end of frame of the last TPDO answering it - t_n, for the cycles
  whose TPDOs all came;
- a late cycle: one whose TPDOs were not all in by the deadline t_n + T.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np

from hil_mock.od import SYNC_COB_ID

__all__ = ["CycleTiming", "Tag"]

Tag = tuple[str, int]
"""A frame's part in the cycles: ("sync", n) or ("tpdo", n)."""


class CycleTiming:
    """Tags the frames of each cycle and collects their timing.

    Parameters
    ----------
    period_s : float > 0, the cycle period T [s]
    feedback_frames : int, TPDOs a cycle's SYNC is answered with (all drives)
    master_id : int, node id of the master (its SYNC starts a cycle)
    """

    def __init__(self, period_s: float, feedback_frames: int, master_id: int) -> None:
        self.period_s = period_s
        self.feedback_frames = feedback_frames
        self.master_id = master_id
        self.cycle = 0  # the cycle whose frames the master sends now
        self.cycles_run = 0
        self.answering: int | None = None  # the cycle whose SYNC the drives answer now
        self._feedback_in: dict[int, list] = {}  # cycle -> [TPDOs in, last end of frame]
        self._feedback_latency = array("d")  # per cycle with all TPDOs in: last end - t_n [s]
        self._sync_latency = array("d")  # per SYNC: its end of frame - t_n [s]
        self._complete: set[int] = set()  # cycles whose TPDOs were all in by t_n + T
        self.late_cycles = 0  # cycles whose TPDOs were not all in by t_n + T

    def start(self, n: int) -> None:
        """Cycle n begins: the master's frames from now on are its own."""
        self.cycle = n
        self.cycles_run += 1

    def tag(self, sender: int | None, cob_id: int) -> Tag | None:
        """The tag of a frame queued by ``sender`` (None: a drive), or None (untimed)."""
        if sender == self.master_id and cob_id == SYNC_COB_ID:
            return ("sync", self.cycle)
        if sender is None and self.answering is not None and 0x180 <= cob_id < 0x500:
            return ("tpdo", self.answering)
        return None

    def sync_ended(self, n: int, end: float) -> None:
        """The SYNC of cycle n left the bus at ``end`` [s]: the drives answer it now."""
        self._sync_latency.append(end - n * self.period_s)
        self.answering = n

    def tpdo_ended(self, n: int, end: float) -> None:
        """A TPDO answering the SYNC of cycle n left the bus at ``end`` [s]."""
        got = self._feedback_in.setdefault(n, [0, end])
        got[0] += 1
        got[1] = end
        if got[0] == self.feedback_frames:
            del self._feedback_in[n]
            self._feedback_latency.append(end - n * self.period_s)
            if end <= (n + 1) * self.period_s + 1e-12:
                self._complete.add(n)  # in by its deadline

    def deadline(self, n: int) -> None:
        """Cycle n's deadline t_n + T has come: late unless all its feedback is in."""
        if n in self._complete:
            self._complete.discard(n)
        else:
            self.late_cycles += 1

    def summary(self, busy_s: float) -> dict[str, Any]:
        """The measured load (``busy_s`` [s] of bus time over the cycles run), SYNC and
        feedback latency (maximum, p99) [s], late cycles, cycles without all feedback."""
        out: dict[str, Any] = {}
        cycles = self.cycles_run
        out["measured_load"] = busy_s / (max(cycles, 1) * self.period_s)
        for name, values in (
            ("sync_latency", self._sync_latency),
            ("feedback_latency", self._feedback_latency),
        ):
            v = np.frombuffer(values, dtype=float) if len(values) else np.zeros(0)
            out[f"{name}_max_s"] = float(v.max()) if v.size else float("nan")
            out[f"{name}_p99_s"] = float(np.percentile(v, 99)) if v.size else float("nan")
        out["late_cycles"] = self.late_cycles
        out["cycles_without_all_feedback"] = cycles - len(self._feedback_latency)
        return out
