"""The scenario resolved once (cosim.experiment.setup.settings_of) and the set-up built on it.

Wiring (what reads what)::

    Scenario --settings_of--> Settings --setup_from--> Setup (+ RunCache) --> variants, ...
"""

import dataclasses
import pathlib
import re

import numpy as np
import pytest

from cosim.experiment.resolved import RunCache, Setup
from cosim.experiment.scenario import load_scenario
from cosim.experiment.settings import Settings
from cosim.experiment.setup import build_setup, settings_of
from zts_fmu.shaping.shaper import Shaper

ROOT = pathlib.Path(__file__).resolve().parents[3]


def test_every_section_resolves_to_its_typed_settings():
    sc = load_scenario().replace({"ztd.t_acc": 0.3, "can.enabled": True, "log.rate_hz": "full"})
    s = settings_of(sc)
    assert isinstance(s, Settings)
    assert (s.run.name, s.run.step, s.run.duration) == (
        sc["scenario.name"], sc["scenario.step"], sc["scenario.duration"],
    )  # fmt: skip
    assert s.run.n_steps == sc.n_steps and s.run.variants == tuple(sc["scenario.variants"])
    assert s.path.start == tuple(sc["path.start"]) and s.path.via == ()
    assert s.profile.profiles_kind == {"jerk_limited": "jerk"}.get(sc["profile.kind"],
                                                                   sc["profile.kind"])  # fmt: skip
    assert s.shaper.kind == sc["shaper.kind"] and s.shaper.band == tuple(sc["shaper.band"])
    assert s.ztd.t_acc == 0.3 and not s.ztd.auto
    assert s.limits.path_speed == sc["profile.v_max"]  # "programmed"
    assert (s.tracker.noise_mm, s.tracker.seed) == (sc["tracker.noise_mm"], sc["tracker.seed"])
    assert s.program.points == tuple(tuple(p) for p in sc["program.points"])
    assert s.program.dwells == tuple(sc["program.dwell"])
    assert s.can is not None and s.can.bitrate == sc["can.bitrate"]
    assert s.log.rate_hz == "full"
    assert settings_of(load_scenario()).can is None  # can.enabled = false: no bus
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.run.step = 0.002  # type: ignore[misc]


def test_a_program_without_dwells_dwells_zero_between_its_moves():
    s = settings_of(load_scenario().replace({"program.dwell": []})).program
    assert s.dwell == () and s.dwells == (0.0,) * (len(s.points) - 1)


def test_the_setup_is_frozen_and_a_replaced_copy_shares_its_cache():
    setup = build_setup(load_scenario().replace({"program.run": False}))
    assert isinstance(setup, Setup) and isinstance(setup.cache, RunCache)
    assert setup.h == setup.settings.run.step and setup.t_acc == "auto"
    assert setup.limits is setup.settings.limits
    with pytest.raises(dataclasses.FrozenInstanceError):
        setup.shaper = None  # type: ignore[misc]
    zv = Shaper([0.5, 0.5], [0.0, 0.1], name="zv")
    other = dataclasses.replace(setup, shaper=zv)
    assert other.cache is setup.cache and other.settings is setup.settings
    assert other.shaper is zv and setup.shaper is not zv
    np.testing.assert_array_equal(other.q_start, setup.q_start)


def test_no_module_below_the_resolver_reads_a_scenario_key():
    # the scenario's keys are read by its parser and its resolver only; the rest of cosim
    # reads the typed settings (the Scenario itself still travels to the log as data)
    raw = re.compile(r'\bsc\["|\.section\(|scenario\["|\.values\["')
    allowed = {"cosim/experiment/scenario.py", "cosim/experiment/setup.py"}
    found = []
    for path in sorted((ROOT / "cosim").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in allowed:
            continue
        for k, line in enumerate(path.read_text().splitlines(), 1):
            if raw.search(line):
                found.append(f"{rel}:{k}: {line.strip()}")
    assert not found, "\n".join(found)
