"""Fault SPEC parsing (errors name the bad part) and the injector's per-frame decisions."""

import pytest

from hil_mock.errors import FaultSpecError
from hil_mock.faults import FaultInjector, FaultRule, node_of_cob_id, parse_faults
from zts_fmu.errors import ZtsError


def test_issue_example_parses():
    rules = parse_faults("drop:node=2,p=0.01;silent:node=4,t=1.0")
    assert rules == [
        FaultRule("drop", node=2, p=0.01),
        FaultRule("silent", node=4, t=1.0),
    ]


def test_every_kind_and_key():
    spec = (
        "drop:node=1,n=3,t=0.5,dur=0.1; delay:ms=2.5,p=0.5 ;duplicate:p=1;reorder:n=2;"
        "silent:node=127,t=0.2,dur=1;drive_fault:node=3,t=0.4,dur=0.05;sync_loss:t=1,dur=0.01;"
    )
    kinds = [r.kind for r in parse_faults(spec)]
    assert kinds == ["drop", "delay", "duplicate", "reorder", "silent", "drive_fault", "sync_loss"]
    assert parse_faults("") == [] and parse_faults(None) == []


@pytest.mark.parametrize(
    "spec, named",
    [
        ("lose:p=0.1", "'lose'"),
        ("drop:nod=2", "'nod'"),
        ("drop:node=two", "node='two'"),
        ("drop:p=1.5", "p=1.5"),
        ("drop:node=0", "node=0"),
        ("drop:node=128", "node=128"),
        ("drop:n=0", "n=0"),
        ("drop:t=-1", "t=-1"),
        ("delay:p=0.1", "needs ms"),
        ("delay:ms=0", "ms=0"),
        ("silent:t=1", "needs node"),
        ("drive_fault:t=1", "needs node"),
        ("drop:p=0.1,n=2", "p or n"),
        ("drop:p=0.1,p=0.2", "'p' given twice"),
        ("silent:node=2,p=0.5", "takes no key 'p'"),
        ("sync_loss:node=2", "takes no key 'node'"),
        ("drop:p", "'p' is not key=value"),
        ("drop:dur=nan", "dur=nan"),
        ("drop:node=1;reorder:ms=3", "'reorder:ms=3'"),
    ],
)
def test_bad_spec_names_the_bad_part(spec, named):
    with pytest.raises(FaultSpecError) as info:
        parse_faults(spec)
    assert named in str(info.value)
    assert isinstance(info.value, ZtsError) and isinstance(info.value, ValueError)


def test_node_of_cob_id():
    assert [node_of_cob_id(c) for c in (0x000, 0x080, 0x081, 0x182, 0x203, 0x584, 0x77F)] == [
        None,
        None,
        1,
        2,
        3,
        4,
        127,
    ]


def decide_all(rules, seed, frames):
    inj = FaultInjector(rules, seed=seed)
    inj.enabled = True
    return [inj.decide(t, cob) for t, cob in frames]


def test_probability_count_window_and_seed():
    frames = [(i * 1e-3, 0x182) for i in range(2000)]
    never = decide_all(parse_faults("drop:p=0"), 1, frames)
    always = decide_all(parse_faults("drop:p=1"), 1, frames)
    assert {a for a, _ in never} == {"pass"} and {a for a, _ in always} == {"drop"}
    some = decide_all(parse_faults("drop:p=0.1"), 1, frames)
    hits = sum(a == "drop" for a, _ in some)
    # binomial(2000, 0.1): mean 200, sd 13.4; 5 sd either side
    assert 133 <= hits <= 267
    assert some == decide_all(parse_faults("drop:p=0.1"), 1, frames)
    assert some != decide_all(parse_faults("drop:p=0.1"), 2, frames)
    counted = decide_all(parse_faults("drop:n=3,t=0.5"), 1, frames)
    dropped = [i for i, (a, _) in enumerate(counted) if a == "drop"]
    assert dropped == [500, 501, 502]
    window = decide_all(parse_faults("drop:t=0.5,dur=0.01"), 1, frames)
    assert [i for i, (a, _) in enumerate(window) if a == "drop"] == list(range(500, 510))
    other_node = decide_all(parse_faults("drop:node=3"), 1, frames)
    assert {a for a, _ in other_node} == {"pass"}


def test_delay_and_silent_semantics():
    inj = FaultInjector(parse_faults("delay:node=2,ms=1.5;silent:node=4"), seed=0)
    assert inj.decide(0.0, 0x182) == ("pass", 0.0)  # disabled until cyclic operation
    inj.enabled = True
    assert inj.decide(0.0, 0x182) == ("delay", pytest.approx(1.5e-3))
    # a silent node loses what it sends, not what the master sends to it
    assert inj.decide(0.0, 0x184)[0] == "drop"
    assert inj.decide(0.0, 0x204, sender=127)[0] == "pass"
    inj.hold(0.0015, "frame")
    assert inj.due(0.001) == [] and inj.due(0.0015) == ["frame"]


def test_every_fault_kind_is_one_registry_entry():
    from hil_mock.faults import FAULT_KINDS, FRAME_KINDS, KINDS

    assert KINDS == tuple(FAULT_KINDS) and set(FRAME_KINDS) < set(KINDS)
    # the SPEC's keys and required keys come from the entry, so parsing follows it
    for name, kind in FAULT_KINDS.items():
        for key in kind.required:
            with pytest.raises(FaultSpecError, match=f"needs {key}"):
                parse_faults(f"{name}:t=0")
    inj = FaultInjector(parse_faults("silent:node=3;sync_loss:n=1;drop:node=2,n=1"), seed=0)
    inj.enabled = True
    # silent takes what node 3 sends, sync_loss the first SYNC, drop node 2's first frame
    assert [inj.decide(0.0, c)[0] for c in (0x183, 0x80, 0x80, 0x182, 0x182)] == [
        "drop",
        "drop",
        "pass",
        "drop",
        "pass",
    ]
    assert inj.summary() == {
        "drop": 1,
        "delay": 0,
        "duplicate": 0,
        "reorder": 0,
        "silent": 1,
        "sync_loss": 1,
    }
