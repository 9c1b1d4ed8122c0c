"""Scenario files: defaults, the built-in file, and errors that name the key."""

from __future__ import annotations

import pytest

from cosim.experiment.scenario import (
    SPEC,
    VARIANTS,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
)
from zts_fmu.errors import ZtsError


def test_builtin_scenario_loads_and_has_every_variant():
    sc = load_scenario()
    assert isinstance(sc, Scenario)
    # every variant but the opt-in ones (the mode-map designs need shaper.kind = "map")
    from cosim.experiment.variants import VARIANTS as REGISTRY

    assert sc["scenario.variants"] == [n for n in VARIANTS if not REGISTRY[n].opt_in]
    assert sc["ztd.t_acc"] == "auto"  # the largest within the hard limits
    assert sc["shaper.band"] == [3.6, 5.4]  # paper IV-B: 4.5 Hz +- 20 %
    assert sc.n_steps == round(sc["scenario.duration"] / sc["scenario.step"])
    assert sc.text is not None and "[scenario]" in sc.text


def test_builtin_file_holds_exactly_the_defaults():
    sc = load_scenario()
    for section, keys in SPEC.items():
        for key, (_check, default) in keys.items():
            assert sc[f"{section}.{key}"] == default, f"{section}.{key}"


def test_missing_keys_take_defaults():
    sc = parse_scenario("[ztd]\nt_acc = 0.25\n")
    assert sc["ztd.t_acc"] == 0.25
    for section, keys in SPEC.items():
        for key, (_check, default) in keys.items():
            if (section, key) != ("ztd", "t_acc"):
                assert sc[f"{section}.{key}"] == default


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[plant]\nfrequency_scle = 1.1\n", r"unknown scenario key 'plant.frequency_scle'"),
        ("[plnt]\nkind = 'python'\n", r"unknown scenario section \[plnt\]"),
        ("[ztd]\nt_acc = 'fast'\n", r"ztd.t_acc = 'fast': expected a time in seconds"),
        ("[ztd]\nt_acc = -0.1\n", r"ztd.t_acc = -0.1: it must be >= 0"),
        ("[can]\nenabled = 1\n", r"can.enabled = 1: expected true or false"),
        ("[shaper]\nimpulses = 2.5\n", r"shaper.impulses = 2.5: expected an integer"),
        ("[shaper]\nband = [5.4, 3.6]\n", r"shaper.band .* lower edge"),
        ("[path]\nstart = [1, 2]\n", r"path.start = \[1, 2\]: expected 3 numbers"),
        ("[plant]\nkind = 'modelica'\n", r"plant.kind = 'modelica': expected one of python, lin"),
        ("[plant]\nkind = 'fmu'\n", r"plant.kind = 'fmu' needs plant.fmu"),
        ("[scenario]\nvariants = ['ztd', 'zdt']\n", r"scenario.variants\[1\] = 'zdt'"),
        (
            "[program]\npoints = [[0,0,0],[1,0,0],[1,1,0]]\ndwell = [0.1]\n",
            r"program.dwell has 1 entries: expected one per move, 2",
        ),
        ("ztd = 3\n", r"ztd must be a table"),
        ("[path]\nkind = 'arc'\n", r"path.kind = 'arc' needs one path.via point, got 0"),
        ("[path]\nkind = 'polyline'\n", r"path.kind = 'polyline' needs at least one path.via"),
        ("[path]\nvia = [[1, 2]]\n", r"path.via\[0\] = \[1, 2\]: expected 3 numbers"),
        ("[ztd\n", r"not valid TOML"),
    ],
)
def test_bad_values_name_the_key(text, match):
    with pytest.raises(ScenarioError, match=match) as info:
        parse_scenario(text, "s.toml")
    assert isinstance(info.value, ZtsError) and isinstance(info.value, ValueError)
    assert str(info.value).startswith("s.toml: ")


def test_replace_checks_each_override_and_keeps_the_rest():
    sc = load_scenario()
    sw = sc.replace({"plant.frequency_scale": 0.8, "ztd.t_acc": 0.25})
    assert sw["plant.frequency_scale"] == 0.8 and sw["ztd.t_acc"] == 0.25
    assert sc["plant.frequency_scale"] == 1.0  # the original is untouched
    assert sw.overrides == {"plant.frequency_scale": 0.8, "ztd.t_acc": 0.25}
    with pytest.raises(ScenarioError, match=r"unknown scenario key 'plant.stiffness'"):
        sc.replace({"plant.stiffness": 2.0})
    with pytest.raises(ScenarioError, match=r"plant.frequency_scale = 0.0: it must be > 0"):
        sc.replace({"plant.frequency_scale": 0.0})
    with pytest.raises(ScenarioError, match=r"expected 'section.key'"):
        sc.replace({"t_acc": 0.3})


def test_unreadable_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match=r"cannot read scenario file .*nope.toml"):
        load_scenario(tmp_path / "nope.toml")
    p = tmp_path / "mine.toml"
    p.write_text("[scenario]\nduration = 1.0\nstep = 0.002\n")
    sc = load_scenario(p)
    assert sc.source == "mine.toml" and sc.n_steps == 500


def test_plant_servo_was_removed_with_a_reason():
    # plant.servo was accepted and read nowhere: a scenario that sets it is told so
    with pytest.raises(ScenarioError, match=r"'plant.servo' was removed: the plants always"):
        parse_scenario("[plant]\nservo = true\n", "s.toml")
    with pytest.raises(ScenarioError, match=r"'plant.servo' was removed"):
        load_scenario().replace({"plant.servo": False})


def test_plant_ports_map_defaults_patterns_lists_and_units():
    from cosim.experiment.plant_ports import DEFAULT_FMU_PORTS

    assert load_scenario()["plant.ports"] == DEFAULT_FMU_PORTS
    sc = parse_scenario(
        '[plant.ports]\nq_ref = { name = "axis{i}.phi_ref", unit = "deg" }\n'
        'q_link = ["a1", "a2", "a3", "a4", "a5", "a6"]\nv_ff = ""\n'
    )
    ports = sc["plant.ports"]
    assert ports["q_ref"] == {"name": "axis{i}.phi_ref", "unit": "deg"}
    assert ports["q_link"] == {"name": ["a1", "a2", "a3", "a4", "a5", "a6"], "unit": "rad"}
    assert ports["v_ff"] == {"name": "", "unit": "rad/s"}
    assert ports["qd_link"] == DEFAULT_FMU_PORTS["qd_link"]  # left out: the default


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[plant.ports]\nq_rf = 'x{i}'\n", r"unknown signal 'plant.ports.q_rf' \(signals"),
        ("[plant.ports]\nq_ref = 'x'\n", r"plant.ports.q_ref.name = 'x': a pattern needs \{i\}"),
        ("[plant.ports]\nq_ref = ['a', 'b']\n", r"plant.ports.q_ref.name: expected 6 variable"),
        (
            "[plant.ports]\nq_ref = { name = 'x{i}', unit = 'mm' }\n",
            r"plant.ports.q_ref.unit = 'mm': q_ref can be given in rad, deg",
        ),
        ("[plant.ports]\nq_link = ''\n", r"plant.ports.q_link: the run needs q_link"),
        ("[plant]\nports = 3\n", r"plant.ports = 3: expected a table"),
    ],
)
def test_bad_plant_ports_name_the_signal(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(text, "s.toml")


def test_shipped_example_default_equals_the_builtin_scenario():
    import pathlib

    here = pathlib.Path(__file__).resolve().parents[3] / "examples" / "scenarios"
    assert load_scenario(here / "default.toml").values == load_scenario().values
    shipped = sorted(p.name for p in here.glob("*.toml"))
    for name in ("default.toml", "plant_fmu.toml", "can.toml", "program.toml", "headroom.toml"):
        assert name in shipped, shipped  # the examples the README and the run tests name
    for name in shipped:
        load_scenario(here / name)  # every shipped scenario parses


def test_limits_default_to_the_programmed_profile_and_the_robot_file():
    import numpy as np

    from cosim.experiment.setup import hard_limits
    from modelica_like_models.robot import JOINT_MAX_ACC, JOINT_MAX_SPEED, JOINT_MAX_TORQUE

    sc = load_scenario()
    lim = hard_limits(sc)
    assert (lim.path_speed, lim.path_acc) == (sc["profile.v_max"], sc["profile.a_max"])
    np.testing.assert_array_equal(lim.joint_speed, JOINT_MAX_SPEED)
    np.testing.assert_array_equal(lim.joint_acc, JOINT_MAX_ACC)
    np.testing.assert_array_equal(lim.joint_torque, JOINT_MAX_TORQUE)
    over = hard_limits(
        parse_scenario("[limits]\npath_speed = 1.25\njoint_acc = 3.0\n"
                       "joint_speed = [1, 2, 3, 4, 5, 6]\n")
    )  # fmt: skip
    assert over.path_speed == 1.25 and over.path_acc == sc["profile.a_max"]
    np.testing.assert_array_equal(over.joint_acc, np.full(6, 3.0))
    np.testing.assert_array_equal(over.joint_speed, np.arange(1.0, 7.0))
    assert sc["ztd.t_acc"] == "auto"
    assert parse_scenario("[ztd]\nt_acc = 0.25\n")["ztd.t_acc"] == 0.25


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[limits]\npath_speed = 'fast'\n", r"limits.path_speed = 'fast': expected a number > 0"),
        ("[limits]\npath_acc = -1\n", r"limits.path_acc = -1.0: it must be > 0"),
        ("[limits]\njoint_speed = [1, 2]\n", r"limits.joint_speed = \[1, 2\]: expected 6 numbers"),
        (
            "[limits]\njoint_torque = [1, 2, 3, 4, 5, 0]\n",
            r"joint_torque\[5\] = 0.0: it must be > 0",
        ),
        ("[ztd]\nt_acc = 'max'\n", r"ztd.t_acc = 'max': expected a time in seconds >= 0 or 'auto'"),
    ],
)
def test_bad_limits_name_the_key(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(text, "s.toml")


# ---- checked at load, before the first variant: t_acc against T, the profile, paths
@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[ztd]\nt_acc = 2.0\n", r"ztd.t_acc = 2.0 s must satisfy 0 <= t_acc < T, with T = 1.5 s "
         r"the unshaped duration of the line"),
        ("[ztd]\nt_acc = 1.2\n", r"T = 1 s the unshaped duration of program move 1 \(0.5 m"),
        ("[ztd]\nt_acc = 1.2\n[program]\nrun = false\n", None),  # the line alone: T = 1.5 s
        ("[ztd]\nt_acc = 0\n", None),  # conventional shaping
        ("[profile]\na_max = 1e300\n", r"profile.a_max = 1e\+300: it must be <= 10000"),
        ("[profile]\nj_max = 1e300\n", r"profile.j_max = 1e\+300: it must be <= 1e\+06"),
        ("[tracker]\nnoise_mm = 1e300\n", r"tracker.noise_mm = 1e\+300: it must be <= 1000"),
        ("[plant]\nfrequency_scale = " + "9" * 400 + "\n", r"the number is too large"),
        ("[shaper]\nimpulses = 40\n", r"shaper.impulses = 40: it must be <= 32"),
        ("[path]\nkind = 'polyline'\nvia = [" + ", ".join(["[1.8, 0.0, 0.8]"] * 1001) + "]\n",
         r"path.via: 1001 points, at most 1000"),
        ("[program]\npoints = [[1.8, 0.0, 0.8], [1.8, 0.0, 0.8]]\ndwell = [0.1]\n",
         r"program move 1 has zero length"),
    ],
)  # fmt: skip
def test_values_a_run_would_fail_on_later_are_refused_at_load(text, match):
    if match is None:
        assert parse_scenario(text, "s.toml")["ztd.t_acc"] in (1.2, 0.0)
        return
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(text, "s.toml")


def test_relative_paths_are_the_scenario_files(tmp_path):
    from cosim.experiment.setup import settings_of

    (tmp_path / "sub").mkdir()
    scen = tmp_path / "sub" / "s.toml"
    scen.write_text(
        '[plant]\nkind = "fmu"\nfmu = "p.fmu"\n[shaper]\nkind = "map"\nmap = "m.json"\n'
    )
    st = settings_of(load_scenario(scen))
    assert st.plant.fmu_path == str(tmp_path / "sub" / "p.fmu")
    assert st.shaper.map == str(tmp_path / "sub" / "m.json")


def test_ssp_export_reads_plant_fmu_from_the_scenario_folder(tmp_path, capsys, monkeypatch):
    from cosim.cli import main

    (tmp_path / "sub").mkdir()
    scen = tmp_path / "sub" / "s.toml"
    scen.write_text('[plant]\nkind = "fmu"\nfmu = "p.fmu"\n[program]\nrun = false\n')
    monkeypatch.chdir(tmp_path)
    assert main(["ssp", "export", "sub/s.toml", "--out", str(tmp_path / "a.ssp")]) == 2
    err = capsys.readouterr().err
    assert f"no such file {str(tmp_path / 'sub' / 'p.fmu')!r}" in err and err.count("\n") == 1
    # a file that is no FMU is refused in the same one line, before anything is built
    (tmp_path / "sub" / "p.fmu").write_text("not a zip")
    assert main(["ssp", "export", "sub/s.toml", "--out", str(tmp_path / "a.ssp")]) == 2
    err = capsys.readouterr().err
    assert "cannot read its model description" in err and err.count("\n") == 1
    assert "building" not in err and not (tmp_path / "a.ssp").exists()
