"""The layering of HOUSE_STYLE: pure cores, and who may import whom."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# what a pure module never imports: I/O, clocks, the wire and the monitoring plane
IO_MODULES = {"asyncio", "socket", "time", "pymavlink", "zenoh", "selectors", "threading", "os", "subprocess",
              "pathlib", "shutil", "tempfile", "signal", "multiprocessing", "concurrent", "urllib", "http",
              "dask", "distributed", "matplotlib", "io"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _calls_open(path: Path) -> bool:
    tree = ast.parse(path.read_text())
    return any(isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "open"
               for n in ast.walk(tree))


# The pure layer (HOUSE_STYLE): the laws and the flight core, the vehicle, the estimator, the
# ground link's protocol modules (sans-I/O; their shell is fcu/links/ground/link.py's datagram
# protocol, which only adapts), the plant and its models, and the shared frames. Packages are
# walked recursively, so a new module under them is pure unless listed in NOT_PURE.
PURE_PACKAGES = ("fcu/core", "fcu/vehicle", "fcu/estimator", "fcu/links/ground")
PURE_MODULES = ("fcu/flight.py", "fcu/config.py", "fcu/params.py", "fcu/autopilot.py",
                "contract/frames.py", "contract/frames_kernel.py", "contract/sensors.py",
                "sim/plant.py", "sim/plant_kernel.py", "sim/payload.py", "sim/disturbance.py", "sim/actuators.py",
                "sim/wind.py", "sim/sensor_models.py", "sim/simulation.py", "gcs_tools/analysis/metrics.py")
NOT_PURE = {"fcu/links/ground/link.py"}  # the asyncio DatagramProtocol over the pure ground link


def _pure_files(root: Path = ROOT) -> list[Path]:
    files = [root / m for m in PURE_MODULES]
    for pkg in PURE_PACKAGES:
        files += sorted((root / pkg).rglob("*.py"))
    return [f for f in files if f.exists() and f.relative_to(root).as_posix() not in NOT_PURE]


def _impurities(f: Path) -> list[str]:
    """What makes ``f`` impure: an I/O module imported, pymavlink outside the ground link's
    protocol modules (they may carry the codec), a call of open()."""
    found = sorted(m for m in _imports(f) if m.split(".")[0] in IO_MODULES - {"pymavlink"})
    if "pymavlink" in {m.split(".")[0] for m in _imports(f)} and f.parent.name != "ground":
        found.append("pymavlink")
    if _calls_open(f):
        found.append("open()")
    return found


def test_cores_vehicle_and_protocols_are_pure():
    files = _pure_files()
    assert len(files) >= 40
    bad = {f.relative_to(ROOT).as_posix(): _impurities(f) for f in files if _impurities(f)}
    assert not bad, f"pure modules with I/O: {bad}"


def test_a_pure_module_that_gains_an_io_import_is_caught(tmp_path):
    """GIVEN a copy of the pure layer WHEN one of its modules (a new one in a sub-package too)
    imports a socket, a clock or opens a file THEN the check names it."""
    for rel in (*PURE_MODULES, *(f.relative_to(ROOT).as_posix() for p in PURE_PACKAGES
                                 for f in (ROOT / p).rglob("*.py"))):
        dst = tmp_path / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / rel).exists():
            dst.write_text((ROOT / rel).read_text())
    core = tmp_path / "fcu/core/position.py"
    core.write_text(core.read_text() + "\nimport socket\n")
    new = tmp_path / "fcu/vehicle/new_mode/hover.py"
    new.parent.mkdir(parents=True, exist_ok=True)
    new.write_text("from time import monotonic\n\ndef f():\n    return open('x')\n")
    bad = {f.relative_to(tmp_path).as_posix(): set(_impurities(f)) for f in _pure_files(tmp_path) if _impurities(f)}
    assert bad == {"fcu/core/position.py": {"socket"}, "fcu/vehicle/new_mode/hover.py": {"time", "open()"}}


def test_fcu_and_sim_never_import_each_other():
    for f in (ROOT / "fcu").rglob("*.py"):
        assert not any(m.split(".")[0] == "sim" for m in _imports(f)), f
    for f in (ROOT / "sim").rglob("*.py"):
        assert not any(m.split(".")[0] == "fcu" for m in _imports(f)), f
    for f in (ROOT / "contract").rglob("*.py"):
        assert not any(m.split(".")[0] in ("fcu", "sim", "gcs_tools") for m in _imports(f)), f


def _gcs_imports(f: Path) -> set[str]:
    return {m for m in _imports(f) if m.split(".")[0] == "gcs_tools"}


def test_only_the_cli_wires_gcs_tools_commands():
    """The CLI (gcs_tools/cli.py) imports the command modules, never the reverse: a library
    (the in-process runner, metrics, a bench) is reachable without the argument parser."""
    for f in (ROOT / "gcs_tools").rglob("*.py"):
        if f.name == "cli.py":
            continue
        assert "gcs_tools.cli" not in _gcs_imports(f), f


def test_the_runner_and_the_metrics_need_no_command_module():
    """The in-process runner (what the tests, the benches and the campaigns fly) and the
    metrics read no options of a command and import no launcher, ground client, bench or report."""
    for rel in ("gcs_tools/inproc_runner.py", "gcs_tools/analysis/metrics.py", "gcs_tools/files.py"):
        found = {m for m in _gcs_imports(ROOT / rel)
                 if m == "gcs_tools.cli_options" or m.split(".")[:2] in (["gcs_tools", "ground"],
                                                                        ["gcs_tools", "analysis"],
                                                                        ["gcs_tools", "bench"],
                                                                        ["gcs_tools", "launch"])
                 and m != "gcs_tools.analysis.metrics"}
        assert not found, (rel, found)


# what a ground client may read of the fcu: PX4's custom-mode numbers (the wire's mode table)
# and the error a bad option raises
GROUND_MAY_IMPORT = {"fcu.vehicle.modes", "fcu.config"}


def test_ground_clients_import_no_vehicle_code():
    """A ground client talks to the vehicle over MAVLink or Zenoh as QGC would: it imports the
    contract (mission files, Zenoh schemas, URLs) and PX4's mode table, never the fcu's flight
    code or the sim."""
    for f in (ROOT / "gcs_tools/ground").rglob("*.py"):
        found = {m for m in _imports(f) if m.split(".")[0] in ("fcu", "sim")} - GROUND_MAY_IMPORT
        assert not found, (f, found)
