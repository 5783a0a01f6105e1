"""`quadsitl zenoh-router`: a Zenoh router for vehicles and watchers on other hosts.

Each fcu (``--zenoh-mode client --zenoh-connect tcp/ROUTER:7447``) and each watcher or
recorder connects to it as a client; the router forwards every quadsitl/<sysid>/** sample,
liveliness token and query between them. The session is the monitoring plane's
(contract.monitoring.open_session: explicit endpoints, multicast scouting off) in router
mode. It runs until SIGINT, SIGTERM or ``--duration`` and closes the session in
``finally``. An endpoint it cannot use (malformed, an unknown protocol, an address not on
this host, a port already taken) is a one-line error naming it (exit 2).
"""

from __future__ import annotations

import re
import signal
import sys
import threading
import time

from contract.monitoring import ZenohOptions, open_session
from fcu.config import ConfigError

DEFAULT_LISTEN = ("tcp/0.0.0.0:7447",)
READY_LINE = "zenoh-router: listening on "

# PROTO/HOST:PORT, HOST an IPv4 address, a name or a bracketed IPv6 address, then zenoh's
# optional ?metadata and #config. Zenoh checks what it listens on when the session opens,
# but a connect endpoint it cannot parse is dropped without a word: checked here for both.
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_ENDPOINT = re.compile(r"^(?P<proto>[\w-]+)/(?P<host>\[[0-9A-Fa-f:.]+\]|[\w.-]+):(?P<port>\d{1,5})(?:[?#].*)?$")
_RUST_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")  # zenoh's error text names its sources
_OS_ERROR = re.compile(r"[A-Z][^:\[\]]*\(os error \d+\)")  # the system's reason, inside zenoh's


def check_endpoint(endpoint: str, option: str) -> None:
    """ConfigError naming ``endpoint`` and ``option`` if an IP endpoint is not
    PROTO/HOST:PORT with a port in 0..65535 (other protocols are left to zenoh)."""
    proto = endpoint.partition("/")[0]
    if proto not in _IP_PROTOCOLS:
        return
    m = _ENDPOINT.match(endpoint)
    if m is None or int(m["port"]) > 65535:
        raise ConfigError(f"zenoh-router: {option} {endpoint}: expected {proto}/HOST:PORT "
                          f"(e.g. {proto}/0.0.0.0:7447)")


def zenoh_reason(exc: BaseException) -> str:
    """Zenoh's error without its source locations, on one line."""
    text = _RUST_LOCATION.sub("", str(exc)).strip()
    if (m := _OS_ERROR.search(text)) is not None:
        return m[0]
    return " ".join(text.split()).rstrip(".") or type(exc).__name__


def _open_router(listen: tuple[str, ...], connect: tuple[str, ...]):
    """The router's session; ConfigError naming the endpoint it cannot listen on."""
    opts = ZenohOptions(mode="router", listen=listen, connect=connect)
    try:
        return open_session(opts)
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError: reported, exit 2
        reason = zenoh_reason(exc)
    bad = next((ep for ep in listen if ep in reason), None)
    if bad is None and len(listen) == 1:
        bad = listen[0]
    if bad is None:  # which one: try each alone (a failed open holds nothing)
        for ep in listen:
            try:
                open_session(ZenohOptions(mode="router", listen=(ep,))).close()
            except Exception as exc:  # noqa: BLE001
                bad, reason = ep, zenoh_reason(exc)
                break
    where = f"cannot listen on {bad}" if bad is not None else "cannot open the router session"
    raise ConfigError(f"zenoh-router: {where}: {reason}")


def run_router(listen: tuple[str, ...], connect: tuple[str, ...] = (), duration_s: float | None = None,
               stop: threading.Event | None = None, out=None) -> int:
    """Open the router, print its ready line, serve until ``stop`` is set (by SIGINT or
    SIGTERM in `quadsitl zenoh-router`) or ``duration_s`` of wall time (s) has passed, then
    close it. Returns 0; ConfigError if an endpoint is unusable."""
    out = out or sys.stdout
    stop = stop or threading.Event()
    for ep in listen:
        check_endpoint(ep, "--listen")
    for ep in connect:
        check_endpoint(ep, "--connect")
    session = _open_router(listen, connect)
    try:
        joined = f" (joining {', '.join(connect)})" if connect else ""
        print(f"{READY_LINE}{', '.join(listen)}{joined}", file=out, flush=True)
        end = time.monotonic() + duration_s if duration_s is not None else None
        while not stop.is_set():
            left = 0.5 if end is None else min(0.5, end - time.monotonic())
            if left <= 0:
                break
            stop.wait(left)  # short slices: a signal handler runs between them at the latest
    finally:
        session.close()
    print("zenoh-router: stopped", file=out, flush=True)
    return 0


def cmd_zenoh_router(args) -> int:
    """`quadsitl zenoh-router [--listen EP]... [--connect EP]... [--duration S]`."""
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"zenoh-router: --duration must be > 0 s, got {args.duration:g}")
    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return run_router(tuple(args.listen or DEFAULT_LISTEN), tuple(args.connect or ()),
                          args.duration, stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
