"""The soak (issue 6, part 5), bounded: the sim and the fcu in lockstep at full speed, flown
from the ground link throughout (missions, arm, takeoff, reposition, RTL, parameter sets,
stream rates, mission downloads), both processes' memory, threads and descriptors sampled.

The full hour is `quadsitl bench soak`. Here the demo scenario is coarsened (inner loop
250 Hz, physics 1 ms) so 90 s of sim time stay well under a minute of wall time; no wall-
clock speed is asserted.
"""

from __future__ import annotations

from gcs_tools.bench import format_soak, run_soak


def test_a_bounded_soak_loses_no_step_and_grows_nothing():
    # GIVEN 90 s of sim time in lockstep at full speed, a ground script commanding throughout
    r = run_soak(90.0, inner_rate_hz=250.0, physics_dt_s=1e-3, max_wall_s=300.0)
    print(format_soak(r))
    # THEN the ground script flew (commands accepted, a mission uploaded and started) ...
    ground = r["ground"]
    assert ground.get("cycle", 0) >= 2 and ground.get("mission upload", 0) >= 1, ground
    assert ground.get("arm: ACCEPTED", 0) >= 2 and ground.get("mission start: ACCEPTED", 0) >= 1, ground
    assert ground.get("param set", 0) >= 5, ground
    # ... no step was lost: the sim ran exactly 90 s / 4 ms steps, the fcu answered each once
    assert r["sim_steps"] == r["expected_steps"] == 22_500, r["sim_line"]
    assert r["fcu_steps"] == r["sim_steps"] + 1 and r["fcu_last_t_s"] == 90.0, r["fcu_line"]
    assert r["stale"] == r["restarts"] == r["handler_errors"] == 0, r["fcu_line"]
    # ... and after the warm-up nothing grew: threads and file descriptors not at all, RSS
    # within the 10 MB that issue 21 allows a day-long run (a leak of one row a step would be
    # more than 20 MB here; the allocator's own steps are a few hundred kB: a looser bound than the
    # measured 0.1 MB so the malloc arena is not what the test checks)
    for proc in ("fcu", "sim"):
        p = r[proc]
        assert p["rss_growth_mb"] < 10.0, (proc, p)
        assert p["threads_end"] <= p["threads_base"] and p["fds_end"] <= p["fds_base"], (proc, p)
    assert r["ok"], r["checks"]
