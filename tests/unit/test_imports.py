"""The layering of HOUSE_STYLE: pure cores, and who may import whom."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IO_MODULES = {"asyncio", "socket", "time", "pymavlink", "zenoh", "selectors", "threading"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_flight_core_and_plant_are_pure():
    files = [*sorted((ROOT / "fcu" / "core").glob("*.py")), ROOT / "fcu" / "flight.py",
             ROOT / "fcu" / "config.py", ROOT / "sim" / "plant.py"]
    for f in files:
        bad = {m for m in _imports(f) if m.split(".")[0] in IO_MODULES}
        assert not bad, f"{f.relative_to(ROOT)} imports {bad}"


def test_fcu_never_imports_sim_and_sim_only_takes_frames_and_codec():
    for f in (ROOT / "fcu").rglob("*.py"):
        assert not any(m.split(".")[0] == "sim" for m in _imports(f)), f
    for f in (ROOT / "sim").rglob("*.py"):
        fcu = {m for m in _imports(f) if m.split(".")[0] == "fcu"}
        assert fcu <= {"fcu.core.frames", "fcu.links.codec", "fcu.links.csvlog", "fcu.links.zenoh_link"}, f"{f.relative_to(ROOT)} imports {fcu}"
