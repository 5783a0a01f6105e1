"""Compiling on a cold numba cache on both cores (gcs_tools.kernel_warmup): it only orders the
compilations, so a flight is the same to the last bit, and the compiled halves are what
the flight core then loads."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_FLY = """
import hashlib, json, sys, dataclasses
from contract.jitcache import cache_is_cold
from fcu.core import kernel as K
from gcs_tools.kernel_warmup import compile_flight_core, sim_is_cold
from gcs_tools.inproc_runner import run_inproc, scenario_config, COLUMNS
from sim.scenario import load_scenario
sc = dataclasses.replace(load_scenario("practical"), duration_s=0.3, fitness_window_s=(0.0, 0.3))
cfg, ref = scenario_config(sc)
out = {"core_cold": cache_is_cold(K.core_step), "sim_cold": sim_is_cold()}
out["split"] = compile_flight_core(cfg, sc)
out["plant_cached"] = not sim_is_cold()
res = run_inproc(sc, cfg, ref)
out["outer_from_cache"] = sum(K.outer.stats.cache_hits.values())
out["inner_here"] = len(K.inner.signatures)
out["rows"] = hashlib.sha256(b"".join(res.cols[c].tobytes() for c in COLUMNS)).hexdigest()
print(json.dumps(out))
"""


def _fly(cache_dir: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir), "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", _FLY], capture_output=True, text=True, env=env, timeout=300,
                          cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_cold_cache_compiles_in_two_halves_and_flies_the_same(tmp_path):
    # GIVEN an empty numba cache
    cold = _fly(tmp_path / "cache")
    # THEN the core and the plant were cold and the halves were compiled apart: the inner
    # half here, the outer half and the plant by forked children, which the flight then
    # loaded from the cache
    assert cold["core_cold"] and cold["sim_cold"] and cold["split"]
    assert cold["inner_here"] == 1 and cold["outer_from_cache"] >= 1 and cold["plant_cached"]
    # WHEN the same flight is flown again on the now warm cache
    warm = _fly(tmp_path / "cache")
    # THEN nothing is compiled apart, and every row is the same to the last bit
    assert not warm["core_cold"] and not warm["sim_cold"] and not warm["split"]
    assert warm["rows"] == cold["rows"]


def test_the_sim_warmup_refuses_a_bad_scenario_and_warms_a_good_one(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    bad = subprocess.run([sys.executable, "-m", "sim.plant_warmup", str(tmp_path / "nope.toml")], capture_output=True,
                         text=True, env=env, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "sim.plant_warmup:" in bad.stderr
    good = subprocess.run([sys.executable, "-m", "sim.plant_warmup", "practical"], capture_output=True, text=True,
                          env=env, timeout=300, cwd=ROOT)
    assert good.returncode == 0, good.stderr[-2000:]
    check = subprocess.run([sys.executable, "-c", "from gcs_tools.kernel_warmup import sim_is_cold; print(sim_is_cold())"],
                           capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)
    assert check.stdout.strip() == "False"
