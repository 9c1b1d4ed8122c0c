"""A master's wiring as a graph: every connection checked, then the feedthrough order.

Block A must be evaluated before block B when B reads an output of A that A computes from
its own inputs in the same step (a feedthrough output); a state-only output is valid as
soon as the last step returned, so it imposes no order. A cycle of feedthrough paths
between ports is an algebraic loop: no order exists, and the error names the ports.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from zts_fmu.errors import ZtsError

__all__ = ["WiringError", "split_ref", "port_type", "check_wiring", "block_order"]

Driven = dict[tuple[str, str], tuple[str, str]]
"""Input (block, port) -> the output (block, port) that drives it."""

_DIMENSIONLESS = {"1", "rad"}  # SI: the radian is a dimensionless derived unit


class WiringError(ZtsError, ValueError):
    """A connection or block set-up is invalid; the message names the ports involved."""


def split_ref(ref: str) -> tuple[str, str]:
    """'block.port' -> (block, port); the port name may hold further dots."""
    if not isinstance(ref, str) or ref.count(".") < 1:
        raise WiringError(f"port reference {ref!r} must be 'block.port'")
    block, port = ref.split(".", 1)
    return block, port


def port_type(port: Any) -> str:
    """A port's value type (zts_fmu.blocks.contract.Port.type; Float64 when it has none)."""
    return getattr(port, "type", "Float64")


def _units_compatible(a: str, b: str) -> bool:
    """Equal units, an unspecified one, or two dimensionless ones."""
    return not a or not b or a == b or (a in _DIMENSIONLESS and b in _DIMENSIONLESS)


def _port(blocks: Mapping[str, Any], block: str, port: str, kind: str, ref: str) -> Any:
    if block not in blocks:
        raise WiringError(f"{ref}: no block named {block!r} (blocks: {sorted(blocks)})")
    b = blocks[block]
    table = b.output_ports if kind == "output" else b.input_ports
    if port not in table:
        raise WiringError(
            f"{ref}: block {block!r} has no {kind} port {port!r} ({kind}s: {sorted(table)})"
        )
    return table[port]


def _check_connection(ref: str, so: Any, di: Any, src: str, dst: str) -> None:
    """Output port ``so`` of ``src`` into input port ``di`` of ``dst``: size, type, unit."""
    if so.size != di.size:
        raise WiringError(
            f"{ref}: size mismatch, output {src} has {so.size} entries, input {dst} has {di.size}"
        )
    if port_type(so) != port_type(di):
        raise WiringError(
            f"{ref}: type mismatch, output {src} is {port_type(so)}, input {dst} is {port_type(di)}"
        )
    if not _units_compatible(so.unit, di.unit):
        raise WiringError(
            f"{ref}: unit mismatch, output {src} is in {so.unit!r}, input {dst} in {di.unit!r}"
        )


def _driven_inputs(
    blocks: Mapping[str, Any], connections: Sequence[tuple[str, str, str, str]]
) -> Driven:
    """Every connection checked; each input with the output that drives it."""
    driven: Driven = {}
    for sb, sp, db, dp in connections:
        ref = f"connection {sb}.{sp} -> {db}.{dp}"
        so = _port(blocks, sb, sp, "output", ref)
        di = _port(blocks, db, dp, "input", ref)
        _check_connection(ref, so, di, f"{sb}.{sp}", f"{db}.{dp}")
        if (db, dp) in driven:
            other = driven[(db, dp)]
            raise WiringError(
                f"input {db}.{dp} is connected twice: from {other[0]}.{other[1]} and from {sb}.{sp}"
            )
        driven[(db, dp)] = (sb, sp)
    return driven


def _check_block(bname: str, b: Any, driven: Driven) -> None:
    """Every input of a block driven or with a default; its feedthrough names its ports."""
    for pname, port in b.input_ports.items():
        if (bname, pname) not in driven and port.default is None:
            raise WiringError(f"input {bname}.{pname} is not connected and has no default value")
    for out, ins in b.feedthrough.items():
        if out not in b.output_ports:
            raise WiringError(f"block {bname!r} declares feedthrough of unknown output {out!r}")
        for i in ins:
            if i not in b.input_ports:
                raise WiringError(
                    f"block {bname!r}: feedthrough output {out!r} names unknown input {i!r}"
                )


def _check_recorded(blocks: Mapping[str, Any], recorded: Sequence[str]) -> None:
    for s in recorded:
        bn, pn = split_ref(s)
        if bn not in blocks:
            raise WiringError(f"recorded signal {s}: no block named {bn!r}")
        b = blocks[bn]
        if pn not in b.output_ports and pn not in b.input_ports:
            raise WiringError(f"recorded signal {s}: block {bn!r} has no port {pn!r}")


def _check_algebraic_loops(blocks: Mapping[str, Any], driven: Driven) -> None:
    # Port graph: output (B, y) depends on output (A, x) when y is feedthrough of an
    # input of B driven by A.x. A cycle there has no evaluation order at all.
    deps: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for bname, b in blocks.items():
        for out, ins in b.feedthrough.items():
            deps[(bname, out)] = [driven[(bname, i)] for i in ins if (bname, i) in driven]
    state: dict[tuple[str, str], int] = {}

    def visit(node: tuple[str, str], stack: list[tuple[str, str]]) -> None:
        state[node] = 1
        stack.append(node)
        for src in deps.get(node, ()):
            if state.get(src) == 1:
                cyc = stack[stack.index(src) :] + [src]
                path = " <- ".join(f"{b}.{p}" for b, p in cyc)
                raise WiringError(f"algebraic loop through feedthrough outputs: {path}")
            if state.get(src) is None:
                visit(src, stack)
        stack.pop()
        state[node] = 2

    for node in deps:
        if state.get(node) is None:
            visit(node, [])


def check_wiring(
    blocks: Mapping[str, Any],
    connections: Sequence[tuple[str, str, str, str]],
    recorded: Sequence[str],
) -> Driven:
    """Check every connection, block and recorded signal; returns the driven inputs.

    Parameters
    ----------
    blocks : block name -> block (zts_fmu.blocks.contract)
    connections : (source block, output port, destination block, input port)
    recorded : 'block.port' signals to record

    Raises
    ------
    WiringError
        Naming the ports: unknown block or port, size, type or unit mismatch, an input
        connected twice, an unconnected input without a default, a recorded signal that
        does not exist, or an algebraic loop (a cycle of feedthrough paths).
    """
    driven = _driven_inputs(blocks, connections)
    for bname, b in blocks.items():
        _check_block(bname, b, driven)
    _check_recorded(blocks, recorded)
    _check_algebraic_loops(blocks, driven)
    return driven


def block_order(blocks: Mapping[str, Any], driven: Driven) -> list[str]:
    """The blocks in evaluation order (Gauss-Seidel): feedthrough sources first.

    Other connections only set a preference (data-flow order reads better in logs), never a
    constraint; among blocks free to go, the order they were added in decides.

    Raises
    ------
    WiringError
        If blocks depend on each other's feedthrough outputs in a cycle that no port-level
        loop explains.
    """
    names = list(blocks)
    hard: dict[str, set[str]] = {n: set() for n in names}
    soft: dict[str, set[str]] = {n: set() for n in names}
    for (db, _dp), (sb, sp) in driven.items():
        if sb == db:
            continue
        soft[db].add(sb)
        if sp in blocks[sb].feedthrough:
            hard[db].add(sb)
    order: list[str] = []
    done: set[str] = set()
    pending = list(names)
    while pending:
        ready = [n for n in pending if hard[n] <= done]
        if not ready:
            raise WiringError(
                "blocks " + ", ".join(pending) + " depend on each other's feedthrough "
                "outputs in a cycle (no port-level loop): split a block so that "
                "its outputs can be evaluated in one pass"
            )
        preferred = [n for n in ready if soft[n] <= done]
        pick = (preferred or ready)[0]
        order.append(pick)
        done.add(pick)
        pending.remove(pick)
    return order
