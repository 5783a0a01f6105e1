"""`quadsitl fcu --plant px4`: the asyncio shell of the PX4-plant mode (fcu.links.px4_sim_link).

Plays PX4's simulator_mavlink against a simulator written for PX4 SITL: a TCP connection
(retried, and again after the simulator closes it) or UDP in either direction, with 1 Hz
heartbeats until the simulator is heard; the sans-I/O Px4PlantClient does the rest.
"""

from __future__ import annotations

import asyncio
import signal
import sys
import time

from contract.csvlog import RowLog
from contract.iolog import DatagramShell
from contract.urls import parse_endpoint, px4_port_line


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


async def run_px4_service(client, url: str, log_path: str | None,
                          connect_timeout_s: float = 60.0) -> int:
    """--plant px4: play PX4's simulator_mavlink against a simulator written for PX4 SITL.

    ``tcp:HOST:PORT``: connect to the simulator (retrying, as PX4 does), again after it
    closes. ``udp:``/``udpin:HOST:PORT``: bind there and answer the source of the
    simulator's datagrams (PX4's UDP mode). ``udpout:HOST:PORT``: the simulator is bound
    there and waits for a heartbeat (RotorPy's ``udpin:``): bind a free port on HOST and send
    it heartbeats until it talks. Heartbeats go out once a second in every mode, so a
    simulator that starts later, or restarts, finds the fcu; a new connection or peer
    restarts the client (Px4PlantClient.reconnected)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(s, stop.set)
    scheme, host, port = parse_endpoint(url, ("tcp", "udp", "udpin", "udpout"))
    t0 = time.monotonic()
    task = None
    transport = None
    rc = 0
    try:
        if scheme == "tcp":
            task = asyncio.create_task(_px4_tcp(client, host, port, connect_timeout_s, stop))
        else:
            target = (host, port) if scheme == "udpout" else None
            transport, proto = await loop.create_datagram_endpoint(
                lambda: _Px4Datagrams(client, target), local_addr=(host, 0 if target else port))
            h, p = transport.get_extra_info("sockname")[:2]
            if target is None:
                print(px4_port_line(h, p), flush=True)
            else:
                print(f"fcu: PX4 plant mode, sending heartbeats to the simulator on udp:{host}:{port} "
                      f"from udp:{h}:{p}", flush=True)
            task = asyncio.create_task(proto.heartbeats(stop))
        # supervised: the link's task ending by an error stops the process with it (exit 1)
        stopper = asyncio.create_task(stop.wait())
        await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
        stopper.cancel()
        if task.done() and not task.cancelled() and task.exception() is not None:
            exc = task.exception()
            _log(f"fcu: ERROR: the simulator link failed: {exc!r}")
            rc = 1
    finally:
        if task is not None:
            task.cancel()
            try:
                await task
            except asyncio.CancelledError:
                if not task.cancelled():
                    raise
        if transport is not None:
            transport.close()
        if isinstance(client.rows, RowLog):
            client.rows.close()
        print(f"fcu: stopped: {client.steps} PX4 lockstep steps in {time.monotonic() - t0:.2f} s wall, "
              f"{client.duplicates} repeated, {client.rejected + client.codec.rejected} rejected, "
              f"{client.restarts} simulator restarts, {client.stale} stale", flush=True)
    return rc


class _Px4Datagrams(DatagramShell, asyncio.DatagramProtocol):
    """UDP to the simulator: ``target`` is where it waits for a heartbeat (udpout), or None
    to wait for its first datagram (udp). ICMP port unreachable while the simulator is not up
    yet is expected (keep calling it): counted and said at a bounded rate, like every other
    socket error."""

    def __init__(self, client, target: tuple[str, int] | None) -> None:
        super().__init__(_log, "fcu: simulator link")
        self.client = client
        self.target = target
        self.peer = None

    async def heartbeats(self, stop: asyncio.Event, period_s: float = 1.0) -> None:
        """PX4 sends a heartbeat before the simulator's data starts; a simulator waiting
        for one (RotorPy's wait_heartbeat) gets one a second, from before it starts until
        it stops, at its configured address and at the current peer."""
        while not stop.is_set():
            for dest in {self.target, self.peer} - {None}:
                try:
                    self.transport.sendto(self.client.hello() if dest == self.target and self.peer is None
                                          else self.client.heartbeat(), dest)
                except OSError as exc:
                    self.socket_errors.note(f"heartbeat to the simulator at {dest} failed", exc)
            try:
                await asyncio.wait_for(stop.wait(), period_s)
            except TimeoutError:
                pass

    def handle(self, data: bytes, addr) -> list:
        if addr != self.peer:
            # a new address is not a restart (the client tells one from its time going
            # back): the flight goes on, answered where the simulator now talks from; the
            # hello goes at once, whatever this datagram turns out to be
            if self.peer is not None:
                _log(f"fcu: the simulator now talks from {addr[0]}:{addr[1]}")
            self.peer = addr
            self.send([(self.client.hello(), addr)])
        reply = self.client.received(data, stream=False)
        return [(reply, addr)] if reply else []


async def _px4_tcp(client, host: str, port: int, connect_timeout_s: float, stop: asyncio.Event) -> None:
    deadline = time.monotonic() + connect_timeout_s
    _log(f"fcu: PX4 plant mode, connecting to the simulator on tcp:{host}:{port}")
    while not stop.is_set():
        try:
            reader, writer = await asyncio.open_connection(host, port)
        except OSError:
            if time.monotonic() > deadline:
                _log(f"fcu: no simulator on tcp:{host}:{port} after {connect_timeout_s:.0f} s; stopping")
                stop.set()
                return
            await asyncio.sleep(0.2)
            continue
        _log(f"fcu: connected to the simulator on tcp:{host}:{port}")
        client.reconnected()
        beat = asyncio.create_task(_px4_tcp_heartbeats(client, writer))
        try:
            writer.write(client.hello())
            while True:
                data = await reader.read(65536)
                if not data:
                    _log("fcu: the simulator closed the connection; waiting for it again")
                    break
                try:
                    reply = client.received(data, stream=True)
                except Exception as exc:  # noqa: BLE001
                    _log(f"fcu: error handling simulator data: {exc!r}")
                    continue
                if reply:
                    writer.write(reply)
                    await _drained(writer)
        except TimeoutError:
            _log(f"fcu: the simulator reads nothing ({writer.transport.get_write_buffer_size()} bytes queued "
                 f"for {DRAIN_TIMEOUT_S:g} s); closing the connection, waiting for it again")
        except (ConnectionError, OSError) as exc:
            _log(f"fcu: simulator link error: {exc}")
        finally:
            beat.cancel()
            writer.close()
        deadline = time.monotonic() + connect_timeout_s


WRITE_BOUND_BYTES = 64 * 1024  # past this much queued for the simulator, wait for it to read ...
DRAIN_TIMEOUT_S = 5.0  # ... at most this long, then drop the connection (a stalled simulator)


async def _drained(writer) -> None:
    """Bounded writes: wait for a simulator that stops reading (TimeoutError after
    DRAIN_TIMEOUT_S), never queue without end."""
    if writer.transport.get_write_buffer_size() > WRITE_BOUND_BYTES:
        await asyncio.wait_for(writer.drain(), DRAIN_TIMEOUT_S)


async def _px4_tcp_heartbeats(client, writer, period_s: float = 1.0) -> None:
    """One HEARTBEAT a second on the TCP connection, as after PX4's first one (none while
    the simulator has not read what is queued)."""
    while True:
        await asyncio.sleep(period_s)
        if writer.transport.get_write_buffer_size() <= WRITE_BOUND_BYTES:
            writer.write(client.heartbeat())
