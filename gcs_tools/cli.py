"""The `quadsitl` command: the argument parser and the dispatch, nothing else.

Each subcommand names the function that runs it ("module:function"); the module is imported
only when that subcommand runs, so `quadsitl --help` and a failing option stay fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from contract.monitoring import DEFAULT_ENDPOINT, add_zenoh_arguments
from fcu.config import CONTROLLER_CHOICES, CONTROLLERS, PRESETS, ConfigError


def _log_rate_hz(text: str) -> float:
    """--ulog-rate-hz: a rate >= 0 (0: every period), refused by argparse otherwise."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v >= 0.0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"a rate >= 0 Hz (0: every period), got {text!r}")
    return v


def _megabytes(text: str) -> float:
    """--log-rotate-mb, --ulog-rotate-mb: a size > 0, refused by argparse otherwise."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v > 0.0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"a size > 0 MB, got {text!r}")
    return v


def _paper(sub) -> None:
    p = sub.add_parser("paper", help="reproduce the paper's Section 4 comparison in one process")
    p.add_argument("--preset", choices=PRESETS, default=None,
                   help="paper (10 kHz, ideal wrench) or practical (1 kHz/250 Hz, motors); picks the "
                        "shipped scenario of that name (default: paper)")
    p.add_argument("--scenario", help="a scenario TOML file or shipped name (default: the preset's)")
    p.add_argument("--controllers", default="nested-adaptive,clatc,asmc,pd",
                   help=f"comma-separated from {','.join(CONTROLLERS)} (ours and px4 are the earlier "
                        "names); nested-adaptive runs both mass laws (default: %(default)s)")
    p.add_argument("--out", help="write summary.json, CSVs and figures to this directory (default: none)")
    p.add_argument("--duration", type=float,
                   help="shorten the run to this many seconds of sim time (s; default: the scenario's)")
    p.add_argument("--no-plots", action="store_true", help="no figures (default: figures with --out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")
    p.set_defaults(func="gcs_tools.analysis.report_cmds:cmd_paper")


def _demo(sub) -> None:
    p = sub.add_parser("demo", help="the main job: fly the demo mission with a payload and report")
    p.add_argument("--out", help="output directory (default: runs/<timestamp>)")
    p.add_argument("--speed", type=float, default=0.0,
                   help="sim speed, x real time; 0 = as fast as possible (default: %(default)s)")
    p.add_argument("--scenario",
                   help="a ground-flown scenario, TOML file or shipped name: demo, or demo_realistic (sensors, "
                        "wind, drag; the fcu flies on its estimator) (default: demo)")
    p.add_argument("--in-process", action="store_true",
                   help="fly it in this process, no sockets (gcs_tools.analysis.demo_inproc; default: sim and fcu "
                        "as two processes in lockstep)")
    p.add_argument("--compare", action="store_true",
                   help="also the in-process comparison with the baselines (default: off)")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, metavar="{" + ",".join(CONTROLLERS) + "}",
                   help="fly the mission with this control law (px4-cascade: PX4's cascade; ours and px4, the "
                        "earlier names, are taken) instead of the scenario's (default: the scenario's, "
                        "nested-adaptive)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")
    p.set_defaults(func="gcs_tools.analysis.demo:cmd_demo")


def _sim(sub) -> None:
    p = sub.add_parser("sim", help="the plant as a process: the lockstep server")
    p.add_argument("--scenario", required=True, help="scenario TOML file or shipped name (required)")
    p.add_argument("--fcu", required=True, help="where the fcu listens, udp:HOST:PORT (required)")
    p.add_argument("--bind", default="udp:127.0.0.1:0", metavar="URL",
                   help="the sim's own socket, udp:HOST:PORT, port 0 = any free port; a known port lets "
                        "the fcu take states from it alone (fcu --sim-peer) (default: %(default)s)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after this much sim time (s); 0 = no end, until SIGINT/SIGTERM "
                        "(default: the scenario's duration_s)")
    p.add_argument("--speed", type=float, default=0.0,
                   help="x real time; 0 = as fast as the fcu answers (default: %(default)s)")
    p.add_argument("--no-lockstep", action="store_true",
                   help="free-run at --speed, the latest command held (default: lockstep)")
    p.add_argument("--spin", action="store_true",
                   help="busy-poll the socket for the fcu's reply instead of sleeping in the kernel: faster "
                        "steps when this process has a core of its own, a core burnt (default: off)")
    p.add_argument("--step-us", type=int, default=0,
                   help="control period (us; default 0: the scenario's inner loop period)")
    p.add_argument("--resend-ms", type=float, default=20.0,
                   help="resend the state after this long without a reply (ms; default: %(default)s)")
    p.add_argument("--fcu-timeout", type=float, default=10.0,
                   help="give up after this long without a reply (s; default: %(default)s)")
    p.add_argument("--reset-counter", type=int,
                   help="ODOMETRY reset_counter, 0-255 (default: the low byte of the pid)")
    p.add_argument("--sysid", type=int, default=1,
                   help="MAVLink system id, the fcu's (default: %(default)s)")
    p.add_argument("--ulog", metavar="FILE",
                   help="write the truth as ULog (PX4 SITL's *_groundtruth topics and the payload truth), "
                        "streamed as it runs; `quadsitl log merge` joins it to the fcu's --ulog (default: none)")
    p.add_argument("--ulog-rate-hz", type=_log_rate_hz, default=100.0, metavar="HZ",
                   help="--ulog: the truth at this rate of sim time, on the fcu log's grid; 0 = every step "
                        "(default: %(default)s)")
    p.add_argument("--ulog-rotate-mb", type=_megabytes, default=None, metavar="MB",
                   help="--ulog: past this size the file is closed as NAME.segN.ulg and NAME.ulg starts "
                        "again, a whole ULog each (default: never)")
    p.add_argument("--log", help="write the state and truth per period to this CSV, streamed as it runs "
                                 "(default: none)")
    p.add_argument("--log-rotate-mb", type=_megabytes, default=None, metavar="MB",
                   help="--log: past this size the file is closed as NAME.segN.csv and NAME.csv starts "
                        "again (default: never)")
    p.add_argument("--stats-json", metavar="FILE",
                   help="write the stop statistics (steps, t_end_s, resends, ..., exit) to this JSON "
                        "file at exit (default: none)")
    add_zenoh_arguments(p, connect_default=(DEFAULT_ENDPOINT,))
    p.set_defaults(func="gcs_tools.launch.sim_main:cmd_sim")


def _fcu(sub) -> None:
    p = sub.add_parser("fcu", help="the flight controller service")
    p.add_argument("--instance", type=int, default=0, metavar="N",
                   help="PX4 SITL's multi-vehicle convention: sysid N+1, ground link on udp port 18570+N, "
                        "telemetry to 14550 and the MAVSDK/offboard port 14540+N (14549 from N = 10), with "
                        "--plant px4 the simulator on tcp port 4560+N; --sysid, --gcs-bind, --gcs and --sim "
                        "override (default: %(default)s)")
    p.add_argument("--sim", default=None,
                   help="listen for the sim on udp:HOST:PORT, port 0 = any free port; with --plant px4 the "
                        "simulator's tcp:HOST:PORT or udp:HOST:PORT (default: udp:127.0.0.1:0; with --plant "
                        "px4 tcp:127.0.0.1:4560+N, PX4's)")
    p.add_argument("--scenario", help="take the [fcu] and [reference] tables of this scenario "
                                      "(file or shipped name; default: none, --preset's gains)")
    p.add_argument("--preset", choices=PRESETS,
                   help="the gains preset (default: the scenario's, else practical)")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, metavar="{" + ",".join(CONTROLLERS) + "}",
                   help="the control law (ours, px4: the earlier names) (default: the config's, nested-adaptive)")
    p.add_argument("--spin", action="store_true",
                   help="busy-poll the sim's socket instead of waiting in epoll: faster lockstep steps when "
                        "this process has a core of its own, a core burnt (default: off)")
    p.add_argument("--clock", choices=["lockstep", "wall"], default="lockstep",
                   help="lockstep: step on each sim state; wall: loops on wall-clock deadlines "
                        "(default: %(default)s)")
    p.add_argument("--plant", choices=["quadsitl", "px4"], default="quadsitl",
                   help="px4: fly a simulator written for PX4 SITL (HIL_SENSOR/HIL_STATE_QUATERNION in) "
                        "(default: %(default)s)")
    p.add_argument("--vehicle", metavar="FILE",
                   help="vehicle TOML for --plant px4: [fcu] gains/model, [px4] thrust model (default: none)")
    p.add_argument("--reference", choices=["scenario", "ground"], default="scenario",
                   help="scenario: fly the scenario's reference from the start; ground: start disarmed "
                        "and fly what the ground link commands (a scenario with [reference] kind = "
                        "\"ground\" implies it) (default: scenario)")
    p.add_argument("--script", metavar="FILE",
                   help="a script of ground-station steps (fcu.script: upload, arm, takeoff, mission_start, "
                        "gripper, mode...) fed to the ground link on sim time; needs --reference ground "
                        "(default: none)")
    p.add_argument("--sim-peer", metavar="URL",
                   help="the sim's own address, udp:HOST:PORT: ODOMETRY from no other is flown "
                        "(default: the first address with a usable ODOMETRY)")
    p.add_argument("--sim-timeout", type=float, default=1.0,
                   help="report the sim lost after this long without a state (s; default: %(default)s)")
    p.add_argument("--sysid", type=int, default=None,
                   help="MAVLink system id, 1-255 (default: --instance + 1)")
    p.add_argument("--autopilot", choices=["px4", "generic", "ardupilot"], default="px4",
                   help="the dialect the ground link speaks: px4 (MAV_AUTOPILOT_PX4, so ground stations name and "
                        "set PX4's modes), generic (MAV_AUTOPILOT_GENERIC, PX4's modes) or ardupilot "
                        "(MAV_AUTOPILOT_ARDUPILOTMEGA: ArduCopter's mode numbers, GUIDED, relative take-off, "
                        "mission item 0 as home, data streams) (default: %(default)s)")
    p.add_argument("--log", help="write the fcu's per-period log to this CSV, streamed as it flies; a sim "
                                 "restart closes the flight before it as NAME.segN.csv (default: none)")
    p.add_argument("--log-rotate-mb", type=_megabytes, default=None, metavar="MB",
                   help="--log: past this size the file is closed as NAME.segN.csv and NAME.csv starts "
                        "again (default: never)")
    p.add_argument("--ulog", metavar="FILE",
                   help="write the flight log as ULog (PX4's topics: Flight Review, PlotJuggler, pyulog), "
                        "streamed as it flies; a sim restart closes the flight before it as NAME.segN.ulg "
                        "(default: none)")
    p.add_argument("--ulog-rate-hz", type=_log_rate_hz, default=100.0, metavar="HZ",
                   help="--ulog: the per-period topics at this rate of sim time (PX4's logger logs most at "
                        "10-50 Hz); fixes, status changes and messages whenever they happen; 0 = every "
                        "control period (default: %(default)s)")
    p.add_argument("--ulog-rotate-mb", type=_megabytes, default=None, metavar="MB",
                   help="--ulog: past this size the file is closed as NAME.segN.ulg and NAME.ulg starts "
                        "again, a whole ULog each with the parameters as they are (default: never)")
    p.add_argument("--stats-json", metavar="FILE",
                   help="write the stop statistics (steps, duplicates, stale, ..., ground) to this JSON "
                        "file at exit (default: none)")
    p.add_argument("--gcs-bind", default=None, metavar="URL",
                   help="the ground link's own socket, udp:HOST:PORT, port 0 = any "
                        "(default: udp:127.0.0.1:18570+N, PX4 SITL's)")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="send telemetry here too before it talks, udp:HOST:PORT, repeatable "
                        "(default: udp:127.0.0.1:14550, QGroundControl's, and udp:127.0.0.1:14540+N, MAVSDK's)")
    p.add_argument("--no-gcs", action="store_true", help="no ground link (default: one on --gcs-bind)")
    p.add_argument("--home", metavar="LAT,LON,ALT",
                   help="home for the global position and the origin of the sim's HIL_GPS in sensor mode "
                        "(deg, deg, m AMSL; default: the ground link's, PX4 SITL's, the sim's default origin)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing on the ground link with this 32-byte key (raw or 64 hex digits): "
                        "unsigned changes are refused, telemetry is signed; the key is never logged "
                        "(default: unsigned)")
    p.add_argument("--signing-trusted", action="store_true",
                   help="accept SETUP_SIGNING (a new key) on the ground link (default: refused)")
    p.add_argument("--insecure", action="store_true",
                   help="allow a ground link bound outside loopback without --signing-key (default: refused)")
    p.add_argument("--params", metavar="FILE",
                   help="parameter file (QGroundControl .params, or NAME VALUE lines): loaded at start, "
                        "written by MAV_CMD_PREFLIGHT_STORAGE param1=1, re-read by param1=0 (default: none)")
    add_zenoh_arguments(p, listen_default=(DEFAULT_ENDPOINT,))
    p.set_defaults(func="gcs_tools.launch.fcu_main:cmd_fcu")


UP_EPILOG = """\
connecting ground stations (vehicle N = --instance N, the first one 0):
  QGroundControl   listens on UDP 14550, where every vehicle sends: it connects by itself
  MAVProxy         mavproxy.py --master udpout:127.0.0.1:18570          (vehicle N: 18570+N)
                   or, with no QGroundControl running: mavproxy.py --master udpin:127.0.0.1:14550
  MAVSDK 4.x       from mavsdk.asyncio import Configuration, Mavsdk
                   from mavsdk.asyncio.component_type import ComponentType
                   async with Mavsdk(Configuration.create_with_component_type(
                           ComponentType.GROUND_STATION)) as m:
                       await m.add_any_connection("udpin://0.0.0.0:14540")   (vehicle N: 14540+N)
                       drone = await m.first_autopilot(timeout_s=15)
  MAVSDK < 4       drone = System(); await drone.connect(system_address="udp://:14540")
                   (mavsdk_server 3 on: "udpin://0.0.0.0:14540"; udp:// still works, deprecated)
  pymavlink        m = mavutil.mavlink_connection("udpout:127.0.0.1:18570")
                   m.mav.heartbeat_send(6, 8, 0, 0, 0); m.wait_heartbeat()   (say who you are first)
  Zenoh            quadsitl watch   (keys quadsitl/<sysid>/...)

examples:
  quadsitl up                             one vehicle on the ground, real time, until Ctrl-C
  quadsitl up --vehicles 3                sysids 1..3, ground ports 18570..18572, MAVSDK 14540..14542
  quadsitl up --instance 1 --duration 60  sysid 2 on 18571, 60 s of sim time
  quadsitl up --scenario practical --out runs/p   the scripted paper flight, summary.json and CSV
"""


def _up(sub) -> None:
    p = sub.add_parser("up", help="start sims and fcus in lockstep and wire them (a vehicle on the "
                                  "ground until Ctrl-C, like PX4's make px4_sitl)",
                       epilog=UP_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario",
                   help="scenario TOML file or shipped name; one with a scripted reference (practical, "
                        "paper) runs for its duration_s, one flown from the ground ([reference] kind = "
                        "\"ground\", demo) until Ctrl-C (default: none, a vehicle on the ground waiting "
                        "for a ground station: sim/scenarios/ground.toml)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after this much sim time (s) (default: until Ctrl-C; a scripted scenario's "
                        "duration_s)")
    p.add_argument("--speed", type=float, default=None,
                   help="sim speed, x real time; 0 = as fast as possible (default: 1 for a vehicle flown "
                        "from the ground, 0 for a scripted scenario)")
    p.add_argument("--instance", type=int, default=0, metavar="N",
                   help="the first vehicle's PX4 instance: sysid N+1, ground link on udp:127.0.0.1:18570+N, "
                        "telemetry to 14550 and 14540+N (default: %(default)s)")
    p.add_argument("--vehicles", type=int, default=1, metavar="K",
                   help="bring up K vehicles, instances N..N+K-1, each its own sim and fcu, all sending to "
                        "QGroundControl's 14550 (default: %(default)s)")
    p.add_argument("--autopilot", choices=["px4", "generic", "ardupilot"], default="px4",
                   help="the dialect each fcu's ground link speaks (fcu --autopilot) (default: %(default)s)")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="every fcu sends telemetry here before anyone talks, udp:HOST:PORT, repeatable "
                        "(default: udp:127.0.0.1:14550 and the vehicle's udp:127.0.0.1:14540+N)")
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, metavar="{" + ",".join(CONTROLLERS) + "}",
                   help="the control law (ours, px4: the earlier names) (default: the scenario's, nested-adaptive)")
    p.add_argument("--script", metavar="FILE",
                   help="every fcu runs this script of ground-station steps on sim time (fcu --script), for "
                        "a scenario flown from the ground (default: none)")
    p.add_argument("--out", help="write each side's log, and for one vehicle flying a scripted scenario "
                                 "summary.json and the joined CSV, to this directory (default: none)")
    p.add_argument("--no-zenoh", action="store_true", help="no monitoring plane (default: Zenoh on)")
    p.add_argument("--restarts", type=int, default=3, metavar="N",
                   help="a vehicle whose sim dies gets a new sim, one whose fcu dies both anew (a flight from "
                        "the ground again; earlier logs kept as NAME.segK.csv), at most N times; then it stops "
                        "with the reason and the others fly on (default: %(default)s)")
    p.add_argument("--spin", action="store_true",
                   help="every sim and fcu busy-polls its lockstep socket (sim --spin, fcu --spin): for "
                        "machines with a core free per process (default: off)")
    p.add_argument("--zenoh-router", metavar="ENDPOINT",
                   help="every fcu and sim is a Zenoh client of this router, tcp/ADDR:PORT (quadsitl zenoh-router, "
                        "here or on another host) (default: the first fcu's own session on 7447 or a free port)")
    p.add_argument("--ground-host", metavar="ADDR",
                   help="bind each ground link on this address, port 18570+N, e.g. 0.0.0.0 for ground stations "
                        "on other hosts; outside loopback it needs --signing-key or --insecure (default: 127.0.0.1)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="every fcu signs its ground link with this 32-byte key (fcu --signing-key) (default: unsigned)")
    p.add_argument("--insecure", action="store_true",
                   help="allow --ground-host outside loopback without --signing-key (default: refused)")
    p.set_defaults(func="gcs_tools.launch.up:cmd_up")


def _monitoring(sub) -> None:
    p = sub.add_parser("watch", help="live view of the adaptation states over Zenoh")
    p.add_argument("--sysid", type=int, help="only this vehicle (default: any)")
    p.add_argument("--duration", type=float, help="stop after this long (s of wall time; default: until Ctrl-C)")
    p.add_argument("--plain", action="store_true",
                   help="a line per second instead of a live table (default: a table on a terminal)")
    add_zenoh_arguments(p, connect_default=(DEFAULT_ENDPOINT,))
    p.set_defaults(func="gcs_tools.ground.zenoh_tools:cmd_watch")

    p = sub.add_parser("record", help="record the Zenoh samples to JSONL (or CSV per key)")
    p.add_argument("--out", required=True,
                   help="FILE.jsonl, or FILE.csv for <stem>-<key>.csv files (required)")
    p.add_argument("--sysid", type=int, help="only this vehicle (default: any)")
    p.add_argument("--duration", type=float, help="stop after this long (s of wall time; default: until Ctrl-C)")
    p.add_argument("--until-gone", action="store_true",
                   help="stop when the fcu's liveliness token goes (default: off)")
    p.add_argument("--until-sim", type=float, metavar="S",
                   help="stop once every key with a sim time has had a sample at or past S s of sim time "
                        "(default: off)")
    add_zenoh_arguments(p, connect_default=(DEFAULT_ENDPOINT,))
    p.set_defaults(func="gcs_tools.ground.zenoh_tools:cmd_record")

    p = sub.add_parser("plot", help="PNGs from a `quadsitl record` JSONL file")
    p.add_argument("file", help="the JSONL file")
    p.add_argument("--out", help="output directory (default: next to the file, its name without .jsonl)")
    p.set_defaults(func="gcs_tools.ground.zenoh_tools:cmd_plot")


def _ground_args(p) -> None:
    p.add_argument("--url", default="udpout:127.0.0.1:18570",
                   help="pymavlink URL of the fcu's ground link (default: udpout:127.0.0.1:18570)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="wait this long for the vehicle (s; default: %(default)s)")
    p.add_argument("--tlog", help="record the ground link to this .tlog, mavlogdump.py reads it (default: none)")


def _ground(sub) -> None:
    p = sub.add_parser("mission", help="upload, download or clear a mission (.plan or .waypoints)")
    p.add_argument("action", choices=["upload", "download", "clear"], help="what to do")
    p.add_argument("file", nargs="?", default="mission.plan",
                   help="the mission file, .plan or .waypoints (default: mission.plan)")
    _ground_args(p)
    p.set_defaults(func="gcs_tools.ground.station_cmds:cmd_mission")

    p = sub.add_parser("fly", help="upload a mission, arm, fly it, wait until landed; a table per waypoint")
    p.add_argument("file", help="the mission file, .plan or .waypoints")
    p.add_argument("--flight-timeout", type=float, default=600.0,
                   help="give up on the flight after this long (s of wall time; default: %(default)s)")
    _ground_args(p)
    p.set_defaults(func="gcs_tools.ground.station_cmds:cmd_fly")

    p = sub.add_parser("telemetry", help="a live view of mode, position, attitude and m_hat")
    p.add_argument("--duration", type=float, help="stop after this long (s of wall time; default: until Ctrl-C)")
    _ground_args(p)
    p.set_defaults(func="gcs_tools.ground.station_cmds:cmd_telemetry")


def _bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks (speed and memory; not tests) and the robustness grid")
    p.add_argument("what", choices=["inproc", "lockstep", "soak", "fuzz", "robustness", "turbulence", "outdoor",
                                     "campaign", "all"],
                   help="which benchmark; robustness: controllers x sensor noise x wind on one scenario, in "
                        "process, a table of fitness, z dip, m_hat settling and error, tilt and effort; "
                        "turbulence: m_hat and the mass since each payload event with its std over many wind "
                        "seeds of a turbulent scenario (mean error, 2-sigma coverage, sigma against the "
                        "disturbance's bound); outdoor: demo_outdoor's mission over sensor seeds on a GPS, "
                        "RTK and mocap, per controller, against issue 20's targets; all: "
                        "every speed figure in one run (in process, lockstep against its floor, Zenoh's cost, "
                        "the demo's wall time, cold start, RSS); campaign: runs/s of a campaign with 1 and 2 workers, Dask's "
                        "per-task overhead and a cluster estimate; fuzz: hostile datagrams at every port of a "
                        "flying pair and of a PX4-plant fcu, the flight's logs against an undisturbed one's")
    p.add_argument("--runs", type=int, default=5,
                   help="all: runs of each lockstep figure, their median reported (default: %(default)s)")
    p.add_argument("--sim-seconds", type=float, default=3600.0,
                   help="soak: sim time to fly in lockstep at full speed with a ground script (s; default: %(default)s)")
    p.add_argument("--rate-hz", type=float,
                   help="soak: inner loop rate, the outer at half of it (Hz; default: the demo's, 1000)")
    p.add_argument("--datagrams", type=int, default=1_000_000,
                   help="fuzz: hostile datagrams in all (default: %(default)s)")
    p.add_argument("--rate", type=float, default=20_000.0,
                   help="fuzz: datagrams per second sent, about (default: %(default)s)")
    p.add_argument("--up", action="store_true",
                   help="soak: run `quadsitl up --out DIR --speed 0` on the ground scenario as a user does, a "
                        "ground station connecting and leaving every minute of sim time, the RSS of up, fcu and "
                        "sim watched, the logs read back (default: the demo's fcu and sim started directly)")
    p.add_argument("--out", help="soak --up: keep the vehicle's logs in this directory (default: a temporary one)")
    p.add_argument("--no-zenoh", action="store_true", help="soak --up: up --no-zenoh (default: Zenoh on)")
    p.add_argument("--max-wall", type=float,
                   help="soak --up: give up after this much wall time (s; default: 600 + the sim seconds)")
    p.add_argument("--scenario", help="inproc, robustness, turbulence: scenario name or file (default: paper for "
                                      "inproc, realistic for robustness and turbulence); campaign: the SPEC "
                                      "(default: payload_sweep)")
    p.add_argument("--seeds", type=int, default=None,
                   help="turbulence: flights, each with its own wind and sensors seed (default: 40); outdoor: "
                        "sensor seeds per source and controller (default: 4)")
    p.add_argument("--samples", type=int, default=40,
                   help="campaign: samples flown per worker count (default: %(default)s)")
    p.add_argument("--duration", type=float,
                   help="inproc, lockstep, all, robustness: sim time to run (s; default: the scenario's for "
                        "inproc and robustness; 20 for lockstep and all, whose floor runs as many 1 ms periods)")
    p.add_argument("--controllers", default=None,
                   help=f"robustness, outdoor: comma-separated from {','.join(CONTROLLERS)} (ours, px4: the "
                        "earlier names); nested-adaptive flies the scenario's mass law (default: "
                        "nested-adaptive,px4-cascade,pd for robustness, nested-adaptive,px4-cascade for outdoor)")
    p.add_argument("--noise", default="0,1,2,4",
                   help="robustness: sensor-noise scales >= 0, each multiplying every noise density, bias walk "
                        "and std of the scenario's [sensors]; 0 = no noise on the same sensor path, its "
                        "rates and latency (default: %(default)s)")
    p.add_argument("--wind", default="none,light,moderate",
                   help="robustness: turbulence levels from none,light,moderate,severe; none = still air, no "
                        "steady wind either; the others keep the scenario's steady wind (default: %(default)s)")
    p.add_argument("--seed", type=int, default=None,
                   help="robustness: the sensors' seed in every run, the wind's seed + 1 (default: the "
                        "scenario's seeds); turbulence: the seeds are this + 1 .. + --seeds (default: 0)")
    p.add_argument("--workers", type=int, default=2,
                   help="robustness, turbulence, outdoor: runs in parallel, one process each (default: %(default)s)")
    p.add_argument("--markdown", metavar="FILE",
                   help="robustness, turbulence, outdoor: also write the table as Markdown to this file (default: none)")
    p.add_argument("--no-progress", action="store_true",
                   help="robustness, turbulence, outdoor: no progress bar (default: shown)")
    p.add_argument("--profile", action="store_true", help="inproc: also print a cProfile of the loop (default: off)")
    p.add_argument("--json", metavar="FILE", help="write the figures (robustness: every run's metrics) to this "
                                                  "JSON file (default: none)")
    p.set_defaults(func="gcs_tools.bench:cmd_bench")


CAMPAIGN_EPILOG = """\
examples:
  quadsitl campaign sim/campaigns/payload_sweep.toml --out runs/sweep        a LocalCluster, 2 workers
  quadsitl campaign SPEC.toml --out DIR --scheduler tcp://10.0.0.5:8786      an existing Dask scheduler
  quadsitl campaign SPEC.toml --out DIR                                      again: resumes, skips what is done
  quadsitl campaign replay DIR --sample 17                                   that sample's scenario file
"""


def _campaign(sub) -> None:
    p = sub.add_parser("campaign", help="fly a SPEC of many in-process flights on Dask; metrics to Parquet "
                                        "(`campaign replay DIR --sample K` writes one sample's scenario)",
                       epilog=CAMPAIGN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="the campaign SPEC.toml (or a shipped name: payload_sweep); or the word "
                                "replay, then the campaign's DIR")
    p.add_argument("dir", nargs="?", help="replay: the campaign's output directory")
    p.add_argument("--out", help="output directory: runs/ (Parquet parts), summary.json, figures; rerun "
                                 "to resume (required, but for replay)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="a LocalCluster of N worker processes, one thread each (default: 2, the cores)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="an existing Dask scheduler, tcp://HOST:PORT, instead of a LocalCluster (default: none)")
    p.add_argument("--limit", type=int, default=None, metavar="K",
                   help="fly at most K of the samples still to do, then stop (default: all)")
    p.add_argument("--sample", type=int, help="replay: the sample's index (required for replay)")
    p.add_argument("--replay-out", metavar="FILE",
                   help="replay: write the scenario here (default: DIR/replay/sample-K.toml)")
    p.add_argument("--no-plots", action="store_true", help="no figures (default: figures in --out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown)")
    p.set_defaults(func="gcs_tools.campaign:cmd_campaign")


def _zenoh_router(sub) -> None:
    p = sub.add_parser("zenoh-router", help="a Zenoh router linking vehicles and watchers on other hosts")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on, tcp/ADDR:PORT, repeatable (default: tcp/0.0.0.0:7447)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="another router to join, tcp/ADDR:PORT, repeatable (default: none)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after this long (s of wall time; default: until Ctrl-C or SIGTERM)")
    p.set_defaults(func="gcs_tools.launch.zenoh_router:cmd_zenoh_router")


def _log(sub) -> None:
    p = sub.add_parser("log", help="a run's logs for other tools: a flight table as ULog (PX4's format), "
                                   "or the fcu's and the sim's ULogs joined")
    p.add_argument("action", choices=["convert", "merge"],
                   help="convert RUN: flight.csv -> a .ulg for Flight Review, PlotJuggler, pyulog; "
                        "merge A.ulg B.ulg ...: one .ulg of a flight's logs (fcu --ulog with sim --ulog's truth)")
    p.add_argument("inputs", nargs="+", metavar="RUN|ULG",
                   help="convert: a run directory holding flight.csv (demo, up --out) or a flight CSV "
                        "(paper --out); merge: the .ulg files, the first one's info keys kept")
    p.add_argument("--out", metavar="FILE", help="the .ulg to write (convert's default: beside the CSV, "
                                                 "flight.ulg; merge: required)")
    p.set_defaults(func="gcs_tools.analysis.ulog_convert:cmd_log")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadsitl", description="MAVLink SITL flight controller and plant "
                                "for a quadrotor with a changing payload")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_paper, _demo, _sim, _fcu, _up, _monitoring, _ground, _bench, _campaign, _zenoh_router, _log):
        add(sub)
    return p


def _command(spec: str):
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def main(argv: list[str] | None = None) -> int:
    from sim.scenario import ScenarioError

    args = build_parser().parse_args(argv)
    try:
        return _command(args.func)(args)
    except (ScenarioError, ConfigError) as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadsitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
