"""Hosts for SITL tests: Linux network namespaces joined by veth pairs (root only).

``Lab`` creates namespaces and veth pairs between them, each pair a /30 of 10.213.K.0
(the first address on one side, the second on the other, ``lo`` up in every namespace),
and removes them all with ``ip netns del`` on exit. Names carry the test process's pid so
parallel or leftover runs never collide; addresses live inside the namespaces, so two runs
may use the same ones. Processes are started in a namespace with ``ip netns exec``, which
execs the command: the Popen pid is the process, stopped by that pid (gcs_tools.launch.stack).

Run as a script inside a namespace, it is a small MAVLink listener::

    python tests/sitl/netns.py mass-est udpin:10.213.1.1:14550 OUT.jsonl --duration 60

which writes each NAMED_VALUE_FLOAT "MASS_EST" as a JSON line
``{"sysid", "time_boot_ms", "mass_est_kg"}`` (flushed per line) until SIGINT, SIGTERM or
``--duration`` (s of wall time); or a Zenoh client of a router::

    python tests/sitl/netns.py fcus tcp/10.213.1.1:7447 --sysids 1,2,3 --timeout 15

which waits until exactly those fcus' liveliness tokens are seen through the router, asks
each one's quadsitl/<sysid>/fcu/params queryable, and prints one JSON line
``{"alive": [sysids], "params": {sysid: controller}}`` (exit 1 if the tokens never matched).
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field

IP_TIMEOUT_S = 10.0
SUBNET = "10.213"  # 10.213.K.0/30 per link: private, and only inside the namespaces
LISTENER_LINE = "mass-est: listening on "


def ip(*args: str) -> None:
    """One `ip` command, bounded; CalledProcessError (with its stderr) if it fails."""
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=IP_TIMEOUT_S)


def netns_argv(ns: str, argv: list[str]) -> list[str]:
    """``argv`` run inside namespace ``ns``."""
    return ["ip", "netns", "exec", ns, *argv]


@dataclass
class Lab:
    """Namespaces and veth pairs; a context manager that removes them all."""

    tag: str = field(default_factory=lambda: f"qs{os.getpid()}")
    namespaces: list[str] = field(default_factory=list)
    links: int = 0

    def __enter__(self) -> Lab:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def netns(self, role: str) -> str:
        """A new namespace, ``lo`` up; its name."""
        name = f"{self.tag}-{role}"
        ip("netns", "add", name)
        self.namespaces.append(name)
        ip("-n", name, "link", "set", "lo", "up")
        return name

    def link(self, a: str, b: str) -> tuple[str, str]:
        """A veth pair between namespaces ``a`` and ``b`` on its own /30; (address in a,
        address in b). Both ends are created inside the namespaces: nothing is left in
        the root namespace, and deleting a namespace deletes its end and so the pair."""
        self.links += 1
        k = self.links
        end_a, end_b = f"{self.tag}a{k}", f"{self.tag}b{k}"  # <= 15 characters with a 7-digit pid
        ip("link", "add", end_a, "netns", a, "type", "veth", "peer", "name", end_b, "netns", b)
        addr_a, addr_b = f"{SUBNET}.{k}.1", f"{SUBNET}.{k}.2"
        for ns, end, addr in ((a, end_a, addr_a), (b, end_b, addr_b)):
            ip("-n", ns, "addr", "add", f"{addr}/30", "dev", end)
            ip("-n", ns, "link", "set", end, "up")
        return addr_a, addr_b

    def close(self) -> None:
        """Every namespace removed (its veth ends with it); errors are collected and raised
        once all were tried."""
        errors = []
        for name in self.namespaces[::-1]:
            try:
                ip("netns", "del", name)
            except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
                errors.append(f"{name}: {getattr(exc, 'stderr', '') or exc}")
        self.namespaces.clear()
        if errors:
            raise RuntimeError("could not remove namespaces: " + "; ".join(errors))


# --- the MAVLink listener, run inside a namespace --------------------------------------
def _mass_est(url: str, out: str, duration_s: float) -> int:
    import json
    import signal
    import time

    from pymavlink import mavutil

    stop = {"now": False}

    def on_signal(signum, frame) -> None:
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    conn = mavutil.mavlink_connection(url, source_system=250, dialect="common")
    print(f"{LISTENER_LINE}{url}", flush=True)
    end = time.monotonic() + duration_s
    n = 0
    try:
        with open(out, "w") as fh:
            while not stop["now"] and time.monotonic() < end:
                msg = conn.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.2)
                if msg is None or msg.name != "MASS_EST":
                    continue
                fh.write(json.dumps({"sysid": msg.get_srcSystem(), "time_boot_ms": msg.time_boot_ms,
                                     "mass_est_kg": msg.value}) + "\n")
                fh.flush()
                n += 1
    finally:
        conn.close()
    print(f"mass-est: {n} samples to {out}", flush=True)
    return 0


def _fcus(endpoint: str, sysids: set[int], timeout_s: float) -> int:
    import json
    import time

    from contract.monitoring import ZenohOptions, open_session

    session = open_session(ZenohOptions(mode="client", connect=(endpoint,)))  # the router is up: no wait
    try:
        end = time.monotonic() + timeout_s
        alive: set[int] = set()
        while time.monotonic() < end:
            alive = {int(str(r.ok.key_expr).split("/")[1])
                     for r in session.liveliness().get("quadsitl/*/fcu/alive", timeout=1.0) if r.ok is not None}
            if alive == sysids:
                break
            time.sleep(0.1)  # tokens still on their way through the router
        params = {}
        for sysid in sorted(alive):
            for r in session.get(f"quadsitl/{sysid}/fcu/params", timeout=5.0):
                if r.ok is not None:
                    params[sysid] = json.loads(r.ok.payload.to_bytes())["params"]["controller"]
        print(json.dumps({"alive": sorted(alive), "params": params}), flush=True)
        return 0 if alive == sysids else 1
    finally:
        session.close()


def main(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="netns.py")
    sub = p.add_subparsers(dest="what", required=True)
    m = sub.add_parser("mass-est", help="write MASS_EST samples heard on URL as JSON lines")
    m.add_argument("url")
    m.add_argument("out")
    m.add_argument("--duration", type=float, default=60.0)
    f = sub.add_parser("fcus", help="wait for these fcus' liveliness through a router, query their params")
    f.add_argument("endpoint")
    f.add_argument("--sysids", required=True, help="comma-separated")
    f.add_argument("--timeout", type=float, default=15.0)
    args = p.parse_args(argv)
    if args.what == "fcus":
        return _fcus(args.endpoint, {int(s) for s in args.sysids.split(",")}, args.timeout)
    return _mass_est(args.url, args.out, args.duration)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
