"""Fault injection for the virtual CAN bus: SPEC parsing and per-frame decisions.

SPEC is ``KIND:key=value,...;KIND:...`` with KIND one of drop, delay, duplicate, reorder
(frame faults), silent (a node's transmitter is muted: bus-off, it still receives),
drive_fault (the drive raises an internal fault with an EMCY), sync_loss (SYNC frames are
lost). Keys: node (id 1..127), p (probability per frame), n (count of frames), t (start,
s), dur (duration, s), ms (delay, ms). Example: ``drop:node=2,p=0.01;silent:node=4,t=1.0``.

A frame fault applies to the frames of ``node`` (by the node id in the COB-ID; SYNC and
NMT belong to no node) or to all frames if node is not given, inside [t, t + dur), to each
frame with probability p, or to the first n frames, or to all of them if neither is given.
Decisions come from one seeded generator in a fixed order, so two runs with the same seed
make the same decisions.
"""

from __future__ import annotations

import heapq
import math
import random
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from hil_mock.errors import FaultSpecError
from hil_mock.od import SYNC_COB_ID

if TYPE_CHECKING:
    import can

    from hil_mock.events import EventLog

__all__ = [
    "FAULT_KINDS",
    "FaultKind",
    "FRAME_KINDS",
    "KINDS",
    "FaultRule",
    "parse_faults",
    "node_of_cob_id",
    "FaultInjector",
    "FrameSink",
    "DriveFaultSchedule",
]


class FrameSink(Protocol):
    """Where a delayed frame goes out once it is due (``hil_mock.wire.InjectingBus``)."""

    def wire(self, msg: can.Message, t: float) -> None:
        """Put ``msg`` on the wire at t [s]."""


_KEYS = {"node": int, "p": float, "n": int, "t": float, "dur": float, "ms": float}


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault: the keys it takes and needs, and what it does to a frame.

    ``scope`` is "frame" (drop, delay, duplicate, reorder: a frame of ``node``, or any),
    "sender" (silent: what a node sends), "sync" (sync_loss: SYNC frames) or "drive" (a
    drive's own fault, fired by the system at its time; no frame decision).
    """

    name: str
    keys: frozenset
    required: frozenset = frozenset()
    scope: str = "frame"

    def matches(self, rule: FaultRule, cob_id: int, node: int | None, origin: int | None) -> bool:
        """Whether this rule's fault can apply to a frame (before its p / n draw)."""
        if self.scope == "sender":
            return origin == rule.node
        if self.scope == "sync":
            return cob_id == SYNC_COB_ID
        if self.scope == "frame":
            return rule.node is None or node == rule.node
        return False

    def action(self) -> str:
        """What the frame meets: its own name for frame faults, a drop for the others."""
        return self.name if self.scope == "frame" else "drop"


def _kind(
    name: str, keys: Iterable[str], required: Iterable[str] = (), scope: str = "frame"
) -> FaultKind:
    return FaultKind(name, frozenset(keys), frozenset(required), scope)


# The registry of fault kinds: one entry per kind (SPEC order).
FAULT_KINDS = {
    k.name: k
    for k in (
        _kind("drop", {"node", "p", "n", "t", "dur"}),
        _kind("delay", {"node", "p", "n", "t", "dur", "ms"}, {"ms"}),
        _kind("duplicate", {"node", "p", "n", "t", "dur"}),
        _kind("reorder", {"node", "p", "n", "t", "dur"}),
        _kind("silent", {"node", "t", "dur"}, {"node"}, scope="sender"),
        _kind("drive_fault", {"node", "t", "dur"}, {"node"}, scope="drive"),
        _kind("sync_loss", {"t", "dur", "p", "n"}, scope="sync"),
    )
}
KINDS = tuple(FAULT_KINDS)
FRAME_KINDS = tuple(k for k, v in FAULT_KINDS.items() if v.scope == "frame")


@dataclass(frozen=True)
class FaultRule:
    """One parsed fault: kind and its keys (None where not given)."""

    kind: str
    node: int | None = None
    p: float | None = None
    n: int | None = None
    t: float = 0.0
    dur: float | None = None
    ms: float | None = None

    def active(self, t: float) -> bool:
        """True inside [t, t + dur) of this rule."""
        return t >= self.t - 1e-12 and (self.dur is None or t < self.t + self.dur - 1e-12)


def parse_faults(spec: str | None) -> list[FaultRule]:
    """Parse a fault SPEC into rules.

    Parameters
    ----------
    spec : str or None, ``KIND:key=value,...;...`` (empty or None: no faults)

    Returns
    -------
    list of FaultRule, in the order given

    Raises
    ------
    FaultSpecError
        Naming the bad part: an unknown kind, an unknown or repeated key, a key the kind
        does not take, a value that is not a number or out of range, a missing required
        key, or p and n given together.

    Examples
    --------
    >>> [r.kind for r in parse_faults("drop:node=2,p=0.01;silent:node=4,t=1.0")]
    ['drop', 'silent']
    """
    if spec is None or not spec.strip():
        return []
    rules = []
    for part in spec.split(";"):
        part = part.strip()
        if not part:
            continue
        kind, sep, body = part.partition(":")
        kind = kind.strip()
        if kind not in KINDS:
            raise FaultSpecError(
                f"fault {part!r}: unknown kind {kind!r}, expected one of {', '.join(KINDS)}"
            )
        values: dict = {}
        for item in body.split(",") if sep and body.strip() else []:
            key, eq, raw = item.partition("=")
            key = key.strip()
            if not eq:
                raise FaultSpecError(f"fault {part!r}: {item!r} is not key=value")
            if key not in _KEYS:
                raise FaultSpecError(
                    f"fault {part!r}: unknown key {key!r}, expected one of {', '.join(_KEYS)}"
                )
            if key not in FAULT_KINDS[kind].keys:
                raise FaultSpecError(f"fault {part!r}: kind {kind} takes no key {key!r}")
            if key in values:
                raise FaultSpecError(f"fault {part!r}: key {key!r} given twice")
            try:
                value = _KEYS[key](raw.strip())
            except ValueError:
                raise FaultSpecError(
                    f"fault {part!r}: {key}={raw.strip()!r} is not a valid "
                    f"{'integer' if _KEYS[key] is int else 'number'}"
                ) from None
            if isinstance(value, float) and not math.isfinite(value):
                raise FaultSpecError(f"fault {part!r}: {key}={raw.strip()} is not finite")
            _check_range(part, key, value)
            values[key] = value
        missing = FAULT_KINDS[kind].required - set(values)
        if missing:
            raise FaultSpecError(f"fault {part!r}: kind {kind} needs {', '.join(sorted(missing))}")
        if "p" in values and "n" in values:
            raise FaultSpecError(f"fault {part!r}: give p or n, not both")
        rules.append(FaultRule(kind=kind, **values))
    return rules


def _check_range(part: str, key: str, value: float) -> None:
    bad = (
        (key == "node" and not 1 <= value <= 127)
        or (key == "p" and not 0.0 <= value <= 1.0)
        or (key == "n" and value < 1)
        or (key == "t" and value < 0.0)
        or (key in ("dur", "ms") and value <= 0.0)
    )
    if bad:
        allowed = {
            "node": "1..127",
            "p": "0..1",
            "n": ">= 1",
            "t": ">= 0",
            "dur": "> 0",
            "ms": "> 0",
        }[key]
        raise FaultSpecError(f"fault {part!r}: {key}={value} is out of range ({allowed})")


def node_of_cob_id(cob_id: int) -> int | None:
    """The node id a COB-ID belongs to (EMCY, PDO, SDO, heartbeat), None for SYNC / NMT."""
    if cob_id in (0, SYNC_COB_ID) or cob_id > 0x7FF:
        return None
    return (cob_id & 0x7F) or None


class FaultInjector:
    """Per-frame fault decisions for one run.

    Parameters
    ----------
    rules : list of FaultRule (drive_fault rules are read by the system, not here)
    seed : int, seed of the decisions' random generator
    events : EventLog, where every injected fault is recorded (the first
        ``max_events_per_rule`` of each rule, then a count at the end)
    """

    def __init__(
        self,
        rules: Iterable[FaultRule],
        seed: int = 0,
        events: EventLog | None = None,
        max_events_per_rule: int = 50,
    ) -> None:
        self.rules = list(rules)
        self._rng = random.Random(seed)
        self._used = [0] * len(self.rules)
        self._logged = [0] * len(self.rules)
        self.events = events
        self.max_events_per_rule = max_events_per_rule
        self._delayed: list[tuple[float, int, tuple[FrameSink, can.Message]]] = []
        self._seq = 0
        self.counts = {k: 0 for k, v in FAULT_KINDS.items() if v.scope != "drive"}
        self._lock = threading.Lock()  # master and drives send from two threads in real time
        # drive_fault rules are no frame decisions: without others every frame passes
        self._frame_rules = any(FAULT_KINDS[r.kind].scope != "drive" for r in self.rules)
        # off during bring-up: the fault windows are times of cyclic operation
        self.enabled = False

    @property
    def active(self) -> bool:
        """True if a frame may meet a fault now (enabled, and some frame rule given)."""
        return self.enabled and self._frame_rules

    def _hit(self, i: int, rule: FaultRule) -> bool:
        if rule.n is not None:
            if self._used[i] >= rule.n:
                return False
        elif rule.p is not None and self._rng.random() >= rule.p:
            return False
        self._used[i] += 1
        return True

    def _log(self, i: int, t: float, node: int | None, kind: str, detail: str) -> None:
        self.counts[kind] += 1
        if self.events is not None and self._logged[i] < self.max_events_per_rule:
            self._logged[i] += 1
            self.events.record(t, node or 0, "fault_injected", f"{kind} {detail}")

    def decide(self, t: float, cob_id: int, sender: int | None = None) -> tuple[str, float]:
        """What happens to a frame sent at t [s]: ("pass" | "drop" | "duplicate" |
        "reorder" | "delay", delay [s]).

        ``sender`` is the sending node's id if known (the master's id for master frames);
        None means a drive, identified by the COB-ID. A silent node loses what it sends,
        not what is sent to it.
        """
        if not self.active:
            return "pass", 0.0  # nothing to decide: no lock, no generator draw
        with self._lock:
            return self._decide(t, cob_id, sender)

    def _decide(self, t: float, cob_id: int, sender: int | None) -> tuple[str, float]:
        if not self.enabled:
            return "pass", 0.0
        node = node_of_cob_id(cob_id)
        origin = sender if sender is not None else node
        for i, rule in enumerate(self.rules):
            kind = FAULT_KINDS[rule.kind]
            if kind.scope == "drive" or not rule.active(t):
                continue
            if not kind.matches(rule, cob_id, node, origin):
                continue
            if kind.scope != "sender" and not self._hit(i, rule):
                continue
            detail = {"sender": f"0x{cob_id:03X} muted", "sync": "SYNC lost"}.get(
                kind.scope, f"0x{cob_id:03X}"
            )
            self._log(i, t, 0 if kind.scope == "sync" else node, kind.name, detail)
            return kind.action(), (rule.ms or 0.0) * 1e-3
        return "pass", 0.0

    def hold(self, release_t: float, msg: tuple[FrameSink, can.Message]) -> None:
        """Keep a delayed frame (with the bus it goes out on) until release_t [s]."""
        with self._lock:
            heapq.heappush(self._delayed, (release_t, self._seq, msg))
            self._seq += 1

    def due(self, t: float) -> list[tuple[FrameSink, can.Message]]:
        """The delayed frames whose release time is at or before t [s], oldest first."""
        out: list[tuple[FrameSink, can.Message]] = []
        with self._lock:
            while self._delayed and self._delayed[0][0] <= t + 1e-12:
                out.append(heapq.heappop(self._delayed)[2])
        return out

    def summary(self) -> dict:
        """Injected-fault counts by kind."""
        return dict(self.counts)


class DriveFaultSchedule:
    """The drive_fault rules of a run, each due once, at its time ``t`` after the start.

    Parameters
    ----------
    rules : list of FaultRule (the drive_fault ones are taken)
    slack_s : float >= 0, a rule is due this much before its time [s] (virtual time:
        cycle times are sums of periods, a rule at a cycle's time fires in that cycle)
    """

    def __init__(self, rules: Iterable[FaultRule], slack_s: float = 0.0) -> None:
        self.rules = [r for r in rules if FAULT_KINDS[r.kind].scope == "drive"]
        self.slack_s = slack_s
        self._fired: set[int] = set()

    def due(self, t: float) -> Iterator[FaultRule]:
        """The rules that came due by t [s] and have not fired, each marked fired as it is
        yielded (in SPEC order)."""
        for i, rule in enumerate(self.rules):
            if i not in self._fired and t >= rule.t - self.slack_s:
                self._fired.add(i)
                yield rule
