"""MAVSDK (4.x, native binding) flows against the fcu, as against PX4 SITL.

1. connect, health, arm, takeoff, goto (DO_REPOSITION), offboard position setpoints started
   while the goto is still moving, a mission from a QGroundControl plan uploaded, read back
   and flown to the end through MAVSDK's mission progress and ``is_mission_finished()``,
   land, disarm.
2. offboard started on the ground (arm, a position setpoint, ``offboard.start()`` while
   landed: it climbs to the setpoint), a mission ending in a DO item until
   ``is_mission_finished()``, then
   ``return_to_launch()``: home, landed, disarmed.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import socket

import pytest

mavsdk = pytest.importorskip("mavsdk")  # declared in the test extras; here so a bare install says why

from mavsdk.asyncio import Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.component_type import ComponentType  # noqa: E402
from mavsdk.asyncio.plugins.action.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard.offboard import PositionNedYaw  # noqa: E402

from .conftest import start_fcu  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ll(n: float, e: float) -> list[float]:
    k = math.pi / 180 * 6378137.0
    return [HOME[0] + n / k, HOME[1] + e / (k * math.cos(math.radians(HOME[0])))]


def _plan(takeoff: bool = True, do_last: bool = False) -> str:
    """A QGC plan: [takeoff 2 m,] (3, 0) at 2 m, (3, 3) at 2.5 m [, DO_CHANGE_SPEED 2 m/s last:
    MAVSDK calls a mission finished only once its last item, a DO item too, is reached]."""
    def item(cmd, frame, p1=0, pos=None, alt=0.0):
        lat, lon = pos or (0, 0)
        return {"type": "SimpleItem", "command": cmd, "frame": frame, "params": [p1, 0, 0, None, lat, lon, alt],
                "autoContinue": True}
    items = [item(22, 3, pos=_ll(0, 0), alt=2.0)] if takeoff else []
    items += [item(16, 3, pos=_ll(3, 0), alt=2.0), item(16, 3, pos=_ll(3, 3), alt=2.5)]
    if do_last:
        items.append({"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 2.0, -1, 0, 0, 0, 0],
                      "autoContinue": True})
    for i, it in enumerate(items):
        it["doJumpId"] = i + 1
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "test",
                       "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 2,
                                   "hoverSpeed": 2, "plannedHomePosition": list(HOME), "items": items},
                       "geoFence": {"version": 2, "circles": [], "polygons": []},
                       "rallyPoints": {"version": 2, "points": []}})


async def _until(agen, pred, timeout_s: float):
    async def first():
        async for v in agen:
            if pred(v):
                return v
    return await asyncio.wait_for(first(), timeout_s)


async def _poll(call, timeout_s: float, period_s: float = 0.2):
    """Await ``call()`` until it returns something true; that value (a TimeoutError after
    timeout_s)."""
    async def loop():
        while not (v := await call()):
            await asyncio.sleep(period_s)
        return v
    return await asyncio.wait_for(loop(), timeout_s)


class _Modes:
    """The flight modes MAVSDK reports, in order, without repeats (a background task)."""

    def __init__(self, tel) -> None:
        self.seen: list[str] = []
        self._task = asyncio.ensure_future(self._watch(tel))

    async def _watch(self, tel) -> None:
        async for mode in tel.subscribe_flight_mode():
            if not self.seen or self.seen[-1] != mode.name:
                self.seen.append(mode.name)

    def stop(self) -> None:
        self._task.cancel()


async def _tilt_while(tel, work) -> float:
    """The largest tilt (deg) MAVSDK reports while ``work`` runs."""
    worst = 0.0

    async def watch():
        nonlocal worst
        async for e in tel.subscribe_attitude_euler():
            worst = max(worst, math.hypot(e.roll_deg, e.pitch_deg))
    task = asyncio.ensure_future(watch())
    try:
        await work
    finally:
        task.cancel()
    return worst


async def _fly(api_port: int) -> dict:
    out = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        drone = await m.first_autopilot(timeout_s=15)
        assert drone is not None
        tel, act, mis = TelemetryAsync(drone), ActionAsync(drone), MissionRawAsync(drone)
        out["health"] = await _until(tel.subscribe_health_all_ok(), bool, 15)
        await act.set_takeoff_altitude(2.0)
        await act.arm()
        await act.takeoff()
        await _until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 1.8, 30)
        lat, lon = _ll(2.0, -2.0)
        await act.goto_location(lat, lon, HOME[2] + 2.0, 0.0)
        pos = await _until(tel.subscribe_position_velocity_ned(),
                           lambda p: abs(p.position.north_m - 2) < 0.15 and abs(p.position.east_m + 2) < 0.15, 30)
        out["goto"] = (pos.position.north_m, pos.position.east_m)
        # offboard, started while a second goto is still under way (the vehicle is moving
        # away from the offboard target: it brakes, then turns back)
        lat, lon = _ll(-1.0, 1.0)
        await act.goto_location(lat, lon, HOME[2] + 2.0, 0.0)
        await asyncio.sleep(1.0)
        off = OffboardAsync(drone)
        await off.set_position_ned(PositionNedYaw(1.0, -1.0, -2.5, 0.0))
        await off.start()
        out["offboard_active"] = await off.is_active()
        out["tilt_max_deg"] = await _tilt_while(tel, _until(
            tel.subscribe_position_velocity_ned(),
            lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m), (1.0, -1.0, -2.5)) < 0.1,
            40))
        await off.stop()
        # a mission from a QGroundControl plan: uploaded, read back and flown to the end
        plan = await mis.import_qgroundcontrol_mission_from_string(_plan())
        await mis.upload_mission(plan.mission_items)
        out["mission_len"] = len(await mis.download_mission())
        await mis.start_mission()
        prog = await _until(mis.subscribe_mission_progress(), lambda p: p.total > 0 and p.current == p.total, 90)
        out["progress"] = (prog.current, prog.total)
        out["finished"] = await _poll(mis.is_mission_finished, 30)
        await act.land()
        await _until(tel.subscribe_in_air(), lambda ia: not ia, 60)
        await act.disarm()  # accepted also when the auto-disarm came first
        out["armed_after"] = await _until(tel.subscribe_armed(), lambda a: not a, 30)
        p = await _until(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        out["landed_at"] = (p.position.north_m, p.position.east_m)
    return out


def test_mavsdk_flies_the_vehicle(tmp_path, procs):
    api_port = _free_udp_port()
    fcu, port = start_fcu(procs, "demo", "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", f"udp:127.0.0.1:{api_port}")
    assert fcu.wait_line(re.compile("ground link on"), 10.0)
    procs("sim", "sim", "--scenario", "demo", "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    try:
        out = asyncio.run(_fly(api_port))
    finally:
        print("\n".join(fcu.lines[-25:]))  # shown on failure
    assert out["health"] is True
    assert out["offboard_active"] is True
    assert out["tilt_max_deg"] < 20.0  # braked and turned within the 2 m/s^2 limit (11.5 deg)
    assert out["mission_len"] == 3
    assert out["progress"] == (3, 3)
    assert out["finished"] is True
    assert out["armed_after"] is False
    assert math.dist(out["landed_at"], (3.0, 3.0)) < 0.3  # landed below the plan's last waypoint
    assert fcu.proc.poll() is None


async def _ground_offboard_mission_rtl(api_port: int) -> dict:
    out = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        drone = await m.first_autopilot(timeout_s=15)
        assert drone is not None
        tel, act, mis, off = TelemetryAsync(drone), ActionAsync(drone), MissionRawAsync(drone), OffboardAsync(drone)
        modes = _Modes(tel)
        try:
            await _until(tel.subscribe_health_all_ok(), bool, 15)
            # offboard from the ground, as offboard_position_ned.py: arm, a setpoint, start
            await act.arm()
            await off.set_position_ned(PositionNedYaw(0.0, 0.0, -2.0, 0.0))
            out["in_air_before"] = await _until(tel.subscribe_in_air(), lambda ia: True, 5)
            await off.start()
            out["offboard_active"] = await off.is_active()
            pos = await _until(tel.subscribe_position_velocity_ned(),
                               lambda p: abs(p.position.down_m + 2.0) < 0.1 and math.hypot(
                                   p.position.north_m, p.position.east_m) < 0.1, 30)
            out["offboard_at"] = (pos.position.north_m, pos.position.east_m, pos.position.down_m)
            await off.stop()  # to HOLD
            # a mission started in the air, flown until MAVSDK calls it finished
            plan = await mis.import_qgroundcontrol_mission_from_string(_plan(takeoff=False, do_last=True))
            await mis.upload_mission(plan.mission_items)
            await mis.start_mission()
            out["finished"] = await _poll(mis.is_mission_finished, 60)
            out["progress"] = await _until(mis.subscribe_mission_progress(), lambda p: True, 5)
            # RTL: home, down, disarmed
            await act.return_to_launch()
            await _until(tel.subscribe_in_air(), lambda ia: not ia, 60)
            out["armed_after"] = await _until(tel.subscribe_armed(), lambda a: not a, 30)
            p = await _until(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
            out["landed_at"] = (p.position.north_m, p.position.east_m)
            out["home"] = await _until(tel.subscribe_home(), lambda h: True, 5)
        finally:
            modes.stop()
        out["modes"] = modes.seen
    return out


def test_mavsdk_offboard_from_the_ground_mission_finished_and_rtl(tmp_path, procs):
    api_port = _free_udp_port()
    fcu, port = start_fcu(procs, "demo", "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", f"udp:127.0.0.1:{api_port}")
    assert fcu.wait_line(re.compile("ground link on"), 10.0)
    procs("sim", "sim", "--scenario", "demo", "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    try:
        out = asyncio.run(_ground_offboard_mission_rtl(api_port))
        print("MAVSDK modes:", out["modes"])
    finally:
        print("\n".join(fcu.lines[-40:]))  # shown on failure
    assert out["in_air_before"] is False
    assert out["offboard_active"] is True
    assert math.dist(out["offboard_at"], (0.0, 0.0, -2.0)) < 0.15
    assert out["finished"] is True
    assert (out["progress"].current, out["progress"].total) == (3, 3)
    assert out["armed_after"] is False
    assert math.dist(out["landed_at"], (0.0, 0.0)) < 0.3  # back at home (where it armed)
    assert abs(out["home"].latitude_deg - HOME[0]) < 1e-5 and abs(out["home"].longitude_deg - HOME[1]) < 1e-5
    # the modes MAVSDK saw, all by PX4 name: on the ground HOLD, offboard taken off the
    # ground, the mission, the return (RETURN through its descent and touchdown, as PX4)
    modes = out["modes"]
    assert "UNKNOWN" not in modes and modes[0] == "HOLD", modes
    assert modes.index("OFFBOARD") < modes.index("MISSION") < modes.index("RETURN_TO_LAUNCH"), modes
    assert "LAND" not in modes[modes.index("RETURN_TO_LAUNCH"):], modes
    assert fcu.proc.poll() is None
