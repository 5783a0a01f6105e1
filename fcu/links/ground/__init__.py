"""The ground link (DESIGN 5) as a package, one protocol per module (PX4's mavlink_*).

- ``link``: GroundLink / VehicleLink (decode, signing gate, peers, dispatch, the queue)
- ``telemetry``: pure encoders and the stream scheduler (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE)
- ``commands``: COMMAND_LONG / COMMAND_INT, the ack cache, the Commander's commands
- ``mission``: the mission transfer, bound to its partner
- ``params``: the parameter protocol and PREFLIGHT_STORAGE through an injected store
- ``ftp``: a read-only MAVLink FTP server; ``component_metadata``: the parameters' metadata it serves
- ``monitor``: pinned estimates, cannot-carry, rejected-packet STATUSTEXT
- ``offboard``: SET_POSITION_TARGET_LOCAL_NED
"""

from fcu.links.ground.commands import Command, CommandProtocol, VehicleCommands
from fcu.links.ground.health_monitor import LinkConfig
from fcu.links.ground.link import (
    DEFAULT_HOME,
    MAX_PEERS,
    READ_ONLY,
    GroundLink,
    GroundStats,
    VehicleLink,
)
from fcu.links.ground.mavlink_mission import (
    GLOBAL_FRAMES,
    MAX_MISSION_ITEMS,
    GlobalFrames,
    MissionProtocol,
)
from fcu.links.ground.telemetry import (
    CAPABILITIES,
    DEFAULT_RATES_HZ,
    SENSORS,
    SIM_SENSORS,
    STREAM_IDS,
)

__all__ = [
    "CAPABILITIES", "DEFAULT_HOME", "DEFAULT_RATES_HZ", "GLOBAL_FRAMES", "MAX_MISSION_ITEMS", "MAX_PEERS",
    "READ_ONLY", "SENSORS", "SIM_SENSORS", "STREAM_IDS", "Command", "CommandProtocol", "GlobalFrames",
    "GroundLink", "GroundStats", "LinkConfig", "MissionProtocol", "VehicleCommands", "VehicleLink",
]
