import csv
import json
import subprocess
import sys

import pytest

from gcs_tools.inproc_runner import COLUMNS

REQUIRED = ["t_s", "x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps",
            "r_radps"]
REQUIRED += [c + "_d" for c in REQUIRED[1:]]
REQUIRED += ["u_n", "tau_p_nm", "tau_q_nm", "tau_r_nm", "mass_est_kg", "mass_true_kg"]
REQUIRED += [f"w{i}_hat_{a}" for i in (1, 2, 3) for a in "pqr"]


def test_paper_command_writes_summary_csvs_and_figures(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_tools.cli", "paper", "--preset", "practical", "--duration", "0.5",
         "--controllers", "ours,pd", "--out", str(out), "--no-progress"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Table 2" in proc.stdout and "Table 3" in proc.stdout and "paper:nested-adaptive" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "practical" and summary["preset"] == "practical"
    runs = {r["run"]: r for r in summary["runs"]}
    assert set(runs) == {"nested-adaptive-lyapunov", "nested-adaptive-paper", "pd"}  # "ours": the earlier name
    for r in runs.values():
        assert set(r["fitness_pct"]) == {"p", "q", "r", "phi", "theta", "x", "y", "z", "avg"}
        assert set(r["effort"]) == {"u", "tau", "tau_p", "tau_q", "tau_r"}
        assert {"controller", "mass_law", "mass_settle_s", "wall_s", "steps"} <= set(r)
        assert r["steps"] == 500
    with (out / "nested-adaptive-lyapunov.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][: len(COLUMNS)] == list(COLUMNS)
    assert set(REQUIRED) <= set(rows[0])
    assert len(rows) == 502  # header + t = 0 .. 0.5 s
    for fig in ("fig02_rates.png", "fig07_path3d.png", "fig08_mass.png", "fig11_w3_hat.png"):
        assert (out / fig).stat().st_size > 10_000


def _options(parser, zenoh: bool = False):
    """(subcommand, action) for every option of every subcommand: without the shared Zenoh
    group (contract.monitoring.add_zenoh_arguments), or only that group with ``zenoh``."""
    import argparse

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for group in p._action_groups:
            if (group.title == "zenoh") != zenoh:
                continue
            for a in group._group_actions:
                if not isinstance(a, argparse._HelpAction):
                    yield name, p, a


def _undocumented(options) -> list:
    """Options whose help is empty, or says no default, or does not give the default value."""
    import argparse

    bad = []
    for cmd, p, a in options:
        text = (a.help or "") % {"default": a.default, "prog": p.prog}
        if not a.help or a.help == argparse.SUPPRESS:
            bad.append((cmd, a.dest, "no help"))
        elif not a.option_strings:  # a positional: what it is is enough
            continue
        elif not ("default" in text or "required" in text):
            bad.append((cmd, a.dest, "no default"))
        elif a.default not in (None, False) and not isinstance(a.default, bool) and str(a.default) not in text:
            bad.append((cmd, a.dest, f"default {a.default!r} not in the help"))
    return bad


def test_every_option_says_what_it_is_and_its_default():
    from gcs_tools.cli import build_parser

    assert _undocumented(_options(build_parser())) == []


def test_every_zenoh_option_says_its_default():
    from gcs_tools.cli import build_parser

    assert _undocumented(_options(build_parser(), zenoh=True)) == []


def test_up_help_tells_how_to_connect_each_ground_station(capsys):
    from gcs_tools.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["up", "--help"])
    text = capsys.readouterr().out
    for how in ("14550", "mavproxy.py --master udpout:127.0.0.1:18570", "udpin://0.0.0.0:14540",
                "udp://:14540", 'mavlink_connection("udpout:127.0.0.1:18570")', "18570+N", "14540+N"):
        assert how in text, how


def test_fcu_instance_follows_px4s_ports_and_explicit_options_win(monkeypatch):
    # GIVEN the service replaced by a stand-in that keeps its options
    import fcu.service
    from gcs_tools.cli import main

    seen = {}

    async def fake_service(core, reference, opts, **kw):
        seen["opts"] = opts
        return 0

    monkeypatch.setattr(fcu.service, "run_service", fake_service)
    # WHEN the fcu starts as PX4 instance 2 THEN sysid 3, ground port 18572, MAVSDK's 14542
    assert main(["fcu", "--scenario", "ground", "--no-zenoh", "--instance", "2"]) == 0
    o = seen["opts"]
    assert (o.sysid, o.gcs_bind, o.gcs_outputs) == (3, ("127.0.0.1", 18572),
                                                   (("127.0.0.1", 14550), ("127.0.0.1", 14542)))
    assert (o.host, o.port, o.autopilot) == ("127.0.0.1", 0, "px4")
    # and from instance 10 on every instance sends to 14549, as PX4 does
    assert main(["fcu", "--scenario", "ground", "--no-zenoh", "--instance", "12"]) == 0
    assert seen["opts"].gcs_outputs[1] == ("127.0.0.1", 14549) and seen["opts"].sysid == 13
    # WHEN --sysid, --gcs-bind and --autopilot are given THEN they win over the instance's
    assert main(["fcu", "--scenario", "ground", "--no-zenoh", "--instance", "2", "--sysid", "7",
                 "--gcs-bind", "udp:127.0.0.1:0", "--autopilot", "generic"]) == 0
    o = seen["opts"]
    assert (o.sysid, o.gcs_bind, o.autopilot) == (7, ("127.0.0.1", 0), "generic")
    # ArduCopter's dialect (issue 22, item 2)
    assert main(["fcu", "--scenario", "ground", "--no-zenoh", "--autopilot", "ardupilot"]) == 0
    assert seen["opts"].autopilot == "ardupilot"
    # and an instance without a sysid is refused before anything starts
    seen.clear()
    assert main(["fcu", "--scenario", "ground", "--no-zenoh", "--instance", "255"]) == 2
    assert seen == {}


def test_up_passes_each_vehicle_its_instance_and_sim_peer(monkeypatch):
    # GIVEN the launcher's fcu and sim starts replaced by stand-ins that keep their options
    import gcs_tools.launch.up as up
    from gcs_tools.launch.stack import Stack

    started = []

    class FakeChild:
        def __init__(self, name):
            self.name, self.lines, self.stats = name, [], None
            self.proc = type("P", (), {"pid": 1, "poll": lambda s: 0})()

    def fake_fcu(self, scenario, extra=(), *, name="fcu", **kw):
        started.append((name, scenario, list(extra)))
        return FakeChild(name), 5000 + len(started), 18570 + int(extra[extra.index("--instance") + 1])

    def fake_sim(self, scenario, port, speed, extra=(), *, name="sim", **kw):
        started.append((name, scenario, list(extra)))
        return FakeChild(name)

    monkeypatch.setattr(Stack, "start_fcu", fake_fcu)
    monkeypatch.setattr(Stack, "start_sim", fake_sim)
    monkeypatch.setattr(Stack, "stop", lambda self, c: 0)
    # WHEN `up --vehicles 2 --instance 3` runs with no scenario
    r = up.run_up(None, vehicles=2, instance=3, zenoh=False, echo=False, autopilot="ardupilot")
    # THEN two fcus and two sims on the ground scenario, instances 3 and 4, sysids 4 and 5
    assert [(n, s) for n, s, _ in started] == [("fcu4", "ground"), ("sim4", "ground"),
                                                ("fcu5", "ground"), ("sim5", "ground")]
    for (_, _, fcu), (_, _, sim), inst in ((started[0], started[1], 3), (started[2], started[3], 4)):
        assert fcu[fcu.index("--instance") + 1] == str(inst)
        assert fcu[fcu.index("--autopilot") + 1] == "ardupilot"  # every fcu speaks the dialect asked for
        assert sim[sim.index("--sysid") + 1] == str(inst + 1)
        # each fcu takes states only from its own sim's known address
        peer = fcu[fcu.index("--sim-peer") + 1]
        assert peer == sim[sim.index("--bind") + 1]
        # a vehicle flown from the ground has no end of its own, at real time
        assert sim[sim.index("--duration") + 1] == "0.0"
    assert (r["speed"], r["duration_s"], [v["sysid"] for v in r["vehicles"]]) == (1.0, 0.0, [4, 5])


def test_a_scripted_scenario_keeps_its_duration_and_runs_as_fast_as_possible(monkeypatch):
    import gcs_tools.launch.up as up
    from gcs_tools.launch.stack import Stack

    sims = []

    class FakeChild:
        name, lines, stats = "x", [], None
        proc = type("P", (), {"pid": 1, "poll": lambda s: 0})()

    monkeypatch.setattr(Stack, "start_fcu", lambda self, *a, **kw: (FakeChild(), 5000, 18570))
    monkeypatch.setattr(Stack, "start_sim", lambda self, sc, port, speed, extra=(), **kw:
                        sims.append((speed, list(extra))) or FakeChild())
    monkeypatch.setattr(Stack, "stop", lambda self, c: 0)
    up.run_up("practical", zenoh=False, echo=False)
    (speed, extra), = sims
    assert speed == 0.0 and "--duration" not in extra


def test_demo_in_process_runs_the_in_process_demo(tmp_path, monkeypatch):
    # GIVEN the in-process demo replaced by a stand-in that records its output directory
    import gcs_tools.analysis.demo_inproc
    from gcs_tools.cli import main

    seen = []
    monkeypatch.setattr(gcs_tools.analysis.demo_inproc, "run_demo_inprocess", lambda out: seen.append(out) or 7)
    # WHEN `quadsitl demo --in-process --out DIR` runs THEN it is called with DIR, its code returned
    assert main(["demo", "--in-process", "--out", str(tmp_path / "d")]) == 7
    assert seen == [tmp_path / "d"]


def test_the_fcu_takes_stats_json_and_script(tmp_path, monkeypatch):
    # GIVEN the service replaced by a stand-in that keeps its options
    import fcu.service
    from gcs_tools.cli import main

    seen = {}

    async def fake_service(core, reference, opts, **kw):
        seen["opts"] = opts
        return 0

    monkeypatch.setattr(fcu.service, "run_service", fake_service)
    stats, script = str(tmp_path / "s.json"), str(tmp_path / "script.toml")
    # WHEN the fcu starts with --stats-json and --script THEN the service is given both
    assert main(["fcu", "--scenario", "demo", "--no-zenoh", "--gcs-bind", "udp:127.0.0.1:0",
                 "--stats-json", stats, "--script", script]) == 0
    assert (seen["opts"].stats_json, seen["opts"].script_path) == (stats, script)
    # and a script without a vehicle flown from the ground is refused before anything starts
    seen.clear()
    assert main(["fcu", "--scenario", "practical", "--no-zenoh", "--no-gcs", "--script", script]) == 2
    assert seen == {}


def test_a_zenoh_client_listens_on_nothing_unless_asked():
    # a client's default listen port would be its router's on the same host
    from contract.monitoring import options_from_args
    from gcs_tools.cli import build_parser

    peer = options_from_args(build_parser().parse_args(["fcu"]))
    client = options_from_args(build_parser().parse_args(["fcu", "--zenoh-mode", "client",
                                                          "--zenoh-connect", "tcp/10.0.0.5:7447"]))
    asked = options_from_args(build_parser().parse_args(["fcu", "--zenoh-mode", "client",
                                                         "--zenoh-listen", "tcp/127.0.0.1:0"]))
    assert peer.listen and client.listen == () and client.connect == ("tcp/10.0.0.5:7447",)
    assert asked.listen == ("tcp/127.0.0.1:0",)
