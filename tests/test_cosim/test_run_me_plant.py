"""`zts run` with the linear plant as a Model Exchange FMU: the same settle times as the
co-simulation plant (to 1 ms), both built from the same continuous system (the CS form its
exact zero-order-hold discretisation, the ME form integrated by CVODE at rtol 1e-10)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from modelica_like_models.plant_fmu import build_plant_fmu


@pytest.mark.slow
def test_a_model_exchange_plant_settles_like_the_co_simulation_plant(tmp_path):
    runs = {}
    for interface in ("co-simulation", "model-exchange"):
        fmu = build_plant_fmu(2, tmp_path / interface, 1e-3, interface=interface)[0]
        sc = tmp_path / f"{interface}.toml"
        sc.write_text(f'[scenario]\nduration = 3.0\nvariants = ["ztd"]\n[plant]\n'
                      f'kind = "fmu"\nfmu = "{fmu}"\n')  # fmt: skip
        out = subprocess.run([sys.executable, "-m", "cosim", "run", str(sc), "--json",
                              "--no-plots", "--out", str(tmp_path / f"run-{interface}")],
                             capture_output=True, text=True, timeout=900)  # fmt: skip
        assert out.returncode == 0, out.stderr[-2000:]
        runs[interface] = json.loads(out.stdout)["variants"]
    cs, me = runs["co-simulation"], runs["model-exchange"]
    keys = ("settle_s", "settle_true_s", "settle_01mm_s", "settle_01mm_true_s")
    for k in keys:  # measured on 5 variants (unshaped, delayed, ztd, ...): equal to 0 ms
        assert cs["ztd"][k] is not None and abs(me["ztd"][k] - cs["ztd"][k]) <= 1e-3 + 1e-12, k
    assert 1.4 < cs["ztd"]["settle_s"] < cs["ztd"]["settle_01mm_s"] < 3.0
