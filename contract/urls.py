"""Endpoint URLs (pymavlink's style: ``udp:HOST:PORT``, ``tcp:HOST:PORT``) and the lines a
process prints when its sockets are bound, which launchers wait for. One place each."""

from __future__ import annotations

import re

UDP_SCHEMES = ("udp", "udpin", "udpout")


def parse_endpoint(url: str, schemes: tuple[str, ...] = UDP_SCHEMES) -> tuple[str, str, int]:
    """``SCHEME:HOST:PORT`` -> (scheme, host, port); ValueError naming what was expected."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in schemes or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        want = " or ".join(f"{s}:HOST:PORT" for s in schemes)
        raise ValueError(f"expected {want}, got {url!r}")
    return scheme, host, int(port)


def parse_udp_url(url: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (or ``udpout:``/``udpin:``) -> (host, port)."""
    _, host, port = parse_endpoint(url)
    return host, port


# What `quadsitl fcu` prints once its sockets are bound (stdout for the sim port, stderr for
# the ground link), and the patterns that read them back (group 1 host, group 2 port).
def sim_port_line(host: str, port: int) -> str:
    return f"fcu: listening for the sim on udp:{host}:{port}"


def gcs_port_line(host: str, port: int) -> str:
    return f"fcu: ground link on udp:{host}:{port} (MAVLink 2)"


def px4_port_line(host: str, port: int) -> str:
    return f"fcu: PX4 plant mode, listening for the simulator on udp:{host}:{port}"


SIM_PORT_LINE = re.compile(r"fcu: listening for the sim on udp:([\w.\-]+):(\d+)")
GCS_PORT_LINE = re.compile(r"fcu: ground link on udp:([\w.\-]+):(\d+)")
PX4_PORT_LINE = re.compile(r"listening for the simulator on udp:([\w.\-]+):(\d+)")
