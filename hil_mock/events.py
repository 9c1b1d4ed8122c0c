"""The run's event log: every state change, fault and injected fault, with time and node."""

from __future__ import annotations

import threading

__all__ = ["EventLog"]


class EventLog:
    """An append-only list of events ``{"t", "node", "kind", "detail"}``.

    ``t`` is the run's time [s] (virtual or wall-clock since the start), ``node`` the
    CANopen node id (0 for the bus or the whole system). Safe to append from several
    threads (real-time mode).
    """

    def __init__(self) -> None:
        self._events: list[dict] = []
        self._lock = threading.Lock()

    def record(self, t: float, node: int, kind: str, detail: str = "") -> None:
        """Append one event at time t [s]."""
        with self._lock:
            self._events.append(
                {"t": round(float(t), 9), "node": int(node), "kind": kind, "detail": detail}
            )

    def as_list(self) -> list[dict]:
        """A copy of the events in the order they were recorded."""
        with self._lock:
            return [dict(e) for e in self._events]

    def since(self, index: int) -> list[dict]:
        """Copies of the events from position ``index`` on (cheap for a few new ones)."""
        with self._lock:
            return [dict(e) for e in self._events[index:]]

    def __len__(self) -> int:
        return len(self._events)
