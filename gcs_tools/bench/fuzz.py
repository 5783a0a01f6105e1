"""`quadsitl bench fuzz`: a million hostile datagrams (or any number) at every port a vehicle
has, while it flies, and the flight's logs compared byte for byte with an undisturbed run.

Ports: the fcu's lockstep socket, its ground link and the sim's lockstep socket (a flying
pair on the practical scenario, in lockstep as fast as it goes), then an fcu in PX4-plant
mode (``fcu --plant px4``) on a UDP socket of its own and on a TCP connection to a hostile
"simulator" that accepts it. The datagrams come from a seeded generator: every message of
MAVLink's common dialect with hostile field values (NaN, ±inf, extremes, random), as
MAVLink 2 and 1, truncated, bit-flipped, with unknown message ids, concatenated, and plain
random bytes. Pure Python on the core dependencies (no hypothesis: tests/sitl/test_fuzz.py
is the property-based fuzzer; this one is its scale).
"""

from __future__ import annotations

import math
import random
import re
import socket
import time

_FLOATS = (math.nan, math.inf, -math.inf, 3.4028234663852886e38, -3.4028234663852886e38, 1e30, -1.0, 0.0)
_INT_RANGE = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
              "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}


def _value(rng: random.Random, ftype: str, length: int):
    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(length + 1)))
    if ftype in ("float", "double"):
        one = (lambda: rng.choice(_FLOATS)) if rng.random() < 0.6 else (lambda: rng.uniform(-1e6, 1e6))
    else:
        lo, hi = _INT_RANGE[ftype]
        one = lambda: rng.choice((lo, hi, 0, 1)) if rng.random() < 0.5 else rng.randint(lo, hi)  # noqa: E731
    return [one() for _ in range(length)] if length else one()


def _message(rng: random.Random, classes):
    cls = rng.choice(classes)
    # fieldnames/fieldtypes in the XML's order (the constructor's), array_lengths in the wire's
    return cls(*(_value(rng, t, cls.array_lengths[cls.orders[i]]) for i, t in enumerate(cls.fieldtypes)))


def corpus(n: int, seed: int = 21) -> list[bytes]:
    """``n`` hostile datagrams, the same for the same seed."""
    from pymavlink.dialects.v10 import common as v1
    from pymavlink.dialects.v20 import common as v2

    rng = random.Random(seed)
    classes2 = sorted(v2.mavlink_map.values(), key=lambda c: c.id)
    classes1 = sorted((c for c in v1.mavlink_map.values() if c.id < 256), key=lambda c: c.id)
    senders = [(1, 1), (1, 197), (1, 198), (255, 190), (0, 0), (42, 1), (1, 0)]
    mav2, mav1 = v2.MAVLink(None), v1.MAVLink(None)
    mav2.robust_parsing = mav1.robust_parsing = True
    out: list[bytes] = []
    for _ in range(n * 4):
        if len(out) >= n:
            break
        kind = rng.random()
        try:
            if kind < 0.1:
                out.append(rng.randbytes(rng.randrange(0, 300)))
                continue
            v1_frame = kind < 0.25
            mav = mav1 if v1_frame else mav2
            mav.srcSystem, mav.srcComponent = rng.choice(senders)
            frame = bytearray(_message(rng, classes1 if v1_frame else classes2).pack(mav, force_mavlink1=v1_frame))
        except (ValueError, TypeError, OverflowError, KeyError, IndexError, AttributeError):
            continue  # a value the packer refuses (struct range): draw again
        cut = rng.random()
        if cut < 0.15 and len(frame) > 2:
            frame = frame[: rng.randrange(1, len(frame))]  # truncated
        elif cut < 0.35:
            for _ in range(rng.randrange(1, 4)):  # bit flips (a CRC that fails, a length that lies)
                i = rng.randrange(len(frame))
                frame[i] ^= 1 << rng.randrange(8)
        elif cut < 0.45 and not v1_frame and len(frame) > 9:
            frame[7:10] = rng.randrange(20_000, 2**24).to_bytes(3, "little")  # a message id nobody defines
        elif cut < 0.55 and out:
            frame += rng.choice(out)  # two in one datagram
        out.append(bytes(frame[:1400]))
    return out


def _send(sock: socket.socket, data: bytes, addr) -> bool:
    try:
        sock.sendto(data, addr)
        return True
    except OSError:  # a full buffer, ICMP from a socket gone: counted by the caller
        return False


def _flood(sock, datagrams, targets, n_each: int, rate_hz: float, alive) -> dict:
    """``n_each`` datagrams to each target, cycling the corpus, at about ``rate_hz`` datagrams
    a second in all; stops early if ``alive()`` turns false. {"sent", "send_errors", "s"}."""
    sent = errors = 0
    t0 = time.monotonic()
    k = 0
    for i in range(n_each):
        for addr in targets:
            if _send(sock, datagrams[k % len(datagrams)], addr):
                sent += 1
            else:
                errors += 1
            k += 1
        if i % 200 == 199:
            if not alive():
                break
            delay = t0 + sent / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    return {"sent": sent, "send_errors": errors, "s": time.monotonic() - t0}


_FCU_STOP = re.compile(r"fcu: stopped: (\d+) steps .*?, (\d+) stale dropped, (\d+) rejected, (\d+) from other "
                       r"addresses, (\d+) sim restarts, (\d+) handler errors, ground link: (\d+) received .*?, "
                       r"(\d+) commands, (\d+) rejected, (\d+) handler errors")
_SIM_STOP = re.compile(r"sim: (\w+): (\d+) steps, .*?(\d+) rejected, (\d+) from other addresses, (\d+) handler errors")
_ERROR = re.compile(r"\bERROR\b|Traceback")
_PX4_STOP = re.compile(r"fcu: stopped: (\d+) PX4 lockstep steps .*?, (\d+) repeated, (\d+) rejected")


def _digest(path) -> tuple[int, str]:
    """A file's size and SHA-256, read in chunks (the logs run to 100 MB)."""
    import hashlib

    h, n = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            n += len(chunk)
    return n, h.hexdigest()


def _fly(path: str, tmp, name: str, hostile=None) -> dict:
    """One lockstep flight of the scenario at full speed, both logs written; with ``hostile``
    (a function of the three ports and an alive() check) flooding it while it flies."""
    from gcs_tools.launch.stack import Stack, StackError

    fcu_log, sim_log = tmp / f"{name}-fcu.csv", tmp / f"{name}-sim.csv"
    r: dict = {}
    with Stack(echo=False) as st:
        fcu, sim_port, gcs_port = st.start_fcu(path, ["--no-zenoh", "--gcs-bind", "udp:127.0.0.1:0", "--gcs",
                                                      "udp:127.0.0.1:9", "--log", str(fcu_log)])
        if gcs_port is None:
            raise StackError("the fcu has no ground link: " + " | ".join(fcu.lines[-5:]))
        sim = st.start_cli("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{sim_port}", "--speed", "0",
                           "--log", str(sim_log), "--no-zenoh", "--reset-counter", "9")
        m = sim.wait_line(re.compile(r"sim: lockstep socket on udp:127\.0\.0\.1:(\d+)"), 30.0)
        if m is None:
            raise StackError("the sim did not start: " + " | ".join(sim.lines[-5:]))
        if hostile is not None:
            if not fcu.wait_line(re.compile("sim connected"), 30.0):
                raise StackError("the sim did not connect: " + " | ".join(fcu.lines[-5:]))
            r["flood"] = hostile((sim_port, gcs_port, int(m.group(1))),
                                 lambda: sim.proc.poll() is None and fcu.proc.poll() is None)
            r["flight_left"] = sim.proc.poll() is None  # the flood ended before the flight did
        r["sim_rc"] = st.wait(sim, 1800.0)
        r["fcu_rc"] = st.stop(fcu)
    r["sim_line"], r["fcu_line"] = sim.lines[-1] if sim.lines else "", fcu.lines[-1] if fcu.lines else ""
    r["logs"] = tuple(_digest(p) for p in (fcu_log, sim_log))
    r["errors"] = [line for line in (*fcu.lines, *sim.lines) if _ERROR.search(line)][:5]
    return r


def _px4_plant(datagrams, n_udp: int, n_tcp: int, rate_hz: float, tmp) -> dict:
    """An fcu in PX4-plant mode takes n_udp hostile datagrams on its UDP socket, then another
    connects over TCP to a hostile simulator that writes n_tcp of them into the stream (and
    reads what the fcu answers). Both stay up, stop cleanly, and count what they refused."""
    from importlib import resources

    from gcs_tools.launch.stack import Stack, StackError

    vehicle = str(resources.files("fcu.vehicles").joinpath("crazyflie.toml"))
    out: dict = {}
    with Stack(echo=False) as st:
        udp = st.start_cli("fcu-px4-udp", "fcu", "--plant", "px4", "--sim", "udp:127.0.0.1:0", "--vehicle", vehicle,
                           "--log", str(tmp / "px4-udp.csv"))
        m = udp.wait_line(re.compile(r"listening for the simulator on udp:127\.0\.0\.1:(\d+)"), 30.0)
        if m is None:
            raise StackError("the PX4-plant fcu did not start: " + " | ".join(udp.lines[-5:]))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            out["udp"] = _flood(s, datagrams, [("127.0.0.1", int(m.group(1)))], n_udp, rate_hz,
                                lambda: udp.proc.poll() is None)
        out["udp_alive"] = udp.proc.poll() is None
        out["udp_rc"] = st.stop(udp)
        out["udp_line"] = udp.lines[-1] if udp.lines else ""
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as ls:
            ls.bind(("127.0.0.1", 0))
            ls.listen(1)
            ls.settimeout(30.0)
            tcp = st.start_cli("fcu-px4-tcp", "fcu", "--plant", "px4", "--sim", f"tcp:127.0.0.1:{ls.getsockname()[1]}",
                               "--vehicle", vehicle, "--log", str(tmp / "px4-tcp.csv"))
            try:
                conn, _ = ls.accept()
            except TimeoutError:
                raise StackError("the PX4-plant fcu did not connect over TCP: " + " | ".join(tcp.lines[-5:])) from None
            with conn:
                conn.settimeout(5.0)
                sent, read, t0 = 0, 0, time.monotonic()
                for i in range(n_tcp):
                    try:
                        conn.sendall(datagrams[(i * 7) % len(datagrams)])
                        sent += 1
                    except OSError:
                        break
                    if i % 100 == 99:
                        conn.setblocking(False)
                        try:
                            while chunk := conn.recv(65536):
                                read += len(chunk)
                        except (BlockingIOError, InterruptedError):
                            pass
                        except OSError:
                            break
                        conn.settimeout(5.0)
                        if tcp.proc.poll() is not None:
                            break
                        delay = t0 + sent / rate_hz - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                out["tcp"] = {"sent": sent, "read_bytes": read, "s": time.monotonic() - t0}
            out["tcp_alive"] = tcp.proc.poll() is None
            out["tcp_rc"] = st.stop(tcp)
            out["tcp_line"] = tcp.lines[-1] if tcp.lines else ""
        out["errors"] = [line for line in (*udp.lines, *tcp.lines) if _ERROR.search(line)][:5]
    return out


def run_fuzz(datagrams: int = 1_000_000, *, rate_hz: float = 20_000.0, seed: int = 21, corpus_n: int = 20_000,
             duration_s: float | None = None) -> dict:
    """`quadsitl bench fuzz`: ``datagrams`` hostile datagrams in all, three quarters at the
    flying pair's three ports (a third each), the rest at the PX4-plant fcu (half UDP, half
    TCP); the pair's logs equal, byte for byte, those of the same flight undisturbed."""
    import tempfile
    from pathlib import Path

    from sim.scenario import scenario_variant

    if not rate_hz > 0 or datagrams < 4:
        raise ValueError(f"bench fuzz needs --rate > 0 and at least 4 datagrams, got {rate_hz}, {datagrams}")
    n_pair = datagrams * 3 // 4
    n_each = n_pair // 3
    n_px4 = datagrams - 3 * n_each
    if duration_s is None:  # long enough that the flood ends before the flight (at the flood's rate)
        duration_s = max(60.0, 1.5 * n_pair / rate_hz * 3.0)
    r: dict = {"datagrams": datagrams, "rate_hz": rate_hz, "seed": seed, "flight_s": duration_s}
    t0 = time.monotonic()
    data = corpus(corpus_n, seed)
    r["corpus"] = {"n": len(data), "bytes_mean": sum(map(len, data)) / len(data), "s": time.monotonic() - t0}
    with tempfile.TemporaryDirectory(prefix="quadsitl-fuzz-") as tmpdir:
        tmp = Path(tmpdir)
        path = tmp / "practical.toml"
        path.write_text(scenario_variant("practical", duration_s=duration_s,
                                         **{"metrics.fitness_window_s": [0.0, duration_s]}))
        clean = _fly(str(path), tmp, "clean")

        def hostile(ports, alive):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                return _flood(s, data, [("127.0.0.1", p) for p in ports], n_each, rate_hz, alive)

        fuzzed = _fly(str(path), tmp, "fuzzed", hostile)
        r["pair"] = {k: v for k, v in fuzzed.items() if k != "logs"}
        r["log_sha256"] = [d for _, d in fuzzed["logs"]]
        r["clean_lines"] = (clean["fcu_line"], clean["sim_line"])
        r["logs_identical"] = clean["logs"] == fuzzed["logs"]
        r["log_bytes"] = [n for n, _ in fuzzed["logs"]]
        r["px4"] = _px4_plant(data, n_px4 // 2, n_px4 - n_px4 // 2, rate_hz / 2, tmp)
    r["wall_s"] = time.monotonic() - t0
    return _fuzz_checks(r)


def _fuzz_checks(r: dict) -> dict:
    pair, px4 = r["pair"], r["px4"]
    fm, sm = _FCU_STOP.search(pair["fcu_line"]), _SIM_STOP.search(pair["sim_line"])
    if fm:
        steps, stale, rejected, foreign, restarts, errors, received, _, g_rejected, g_errors = map(int, fm.groups())
        pair["fcu"] = {"steps": steps, "stale": stale, "rejected": rejected, "foreign": foreign,
                       "restarts": restarts, "handler_errors": errors, "ground_received": received,
                       "ground_rejected": g_rejected, "ground_handler_errors": g_errors}
    if sm:
        pair["sim"] = {"exit": sm.group(1), "steps": int(sm.group(2)), "rejected": int(sm.group(3)),
                       "foreign": int(sm.group(4)), "handler_errors": int(sm.group(5))}
    for side in ("udp", "tcp"):
        m = _PX4_STOP.search(px4.get(f"{side}_line", ""))
        px4[f"{side}_rejected"] = int(m.group(3)) if m else None
    sent = pair["flood"]["sent"] + px4["udp"]["sent"] + px4["tcp"]["sent"]
    r["sent"] = sent
    f, s = pair.get("fcu", {}), pair.get("sim", {})
    checks = {
        f"{r['datagrams']} datagrams sent": sent >= r["datagrams"],
        "the flight outlasted the flood": pair.get("flight_left", False),
        "logs byte-identical": r["logs_identical"],
        "pair stopped cleanly": pair["sim_rc"] == 0 and pair["fcu_rc"] == 0 and s.get("exit") == "done",
        "no handler error": (f.get("handler_errors") == 0 and f.get("ground_handler_errors") == 0
                             and s.get("handler_errors") == 0 and f.get("stale") == 0 and f.get("restarts") == 0),
        "refusals counted": (f.get("foreign", 0) > 0 and f.get("ground_rejected", 0) > 0
                             and s.get("foreign", 0) > 0),
        "px4-plant up and stopped cleanly": (px4["udp_alive"] and px4["tcp_alive"] and px4["udp_rc"] == 0
                                             and px4["tcp_rc"] == 0),
        "no ERROR or traceback": not pair["errors"] and not px4["errors"],
    }
    r["checks"] = checks
    r["ok"] = all(checks.values())
    return r


def format_fuzz(r: dict) -> str:
    pair, px4 = r["pair"], r["px4"]
    fl = pair["flood"]
    lines = [f"fuzz: {r['sent']} hostile datagrams sent in {r['wall_s']:.0f} s wall (corpus of {r['corpus']['n']}, "
             f"mean {r['corpus']['bytes_mean']:.0f} bytes, seed {r['seed']}; made in {r['corpus']['s']:.1f} s)",
             f"  pair      {fl['sent']} to the fcu's lockstep and ground ports and the sim's socket in "
             f"{fl['s']:.1f} s ({fl['sent'] / max(fl['s'], 1e-9):.0f}/s, {fl['send_errors']} send errors), while "
             f"flying {r['flight_s']:.0f} s of the practical scenario in lockstep"]
    if "fcu" in pair:
        f = pair["fcu"]
        lines.append(f"  fcu       {f['steps']} steps, {f['foreign']} from other addresses (dropped unread), "
                     f"{f['rejected']} rejected, ground link {f['ground_received']} received / "
                     f"{f['ground_rejected']} rejected, {f['handler_errors'] + f['ground_handler_errors']} handler "
                     f"errors, {f['stale']} stale, {f['restarts']} restarts")
    if "sim" in pair:
        s = pair["sim"]
        lines.append(f"  sim       {s['exit']}: {s['steps']} steps, {s['foreign']} from other addresses, "
                     f"{s['rejected']} rejected, {s['handler_errors']} handler errors")
    lines.append(f"  logs      fcu {r['log_bytes'][0]} and sim {r['log_bytes'][1]} bytes: "
                 f"{'the same bytes (SHA-256) as' if r['logs_identical'] else 'DIFFERENT from'} the undisturbed flight's")
    lines.append(f"  px4-plant UDP {px4['udp']['sent']} datagrams in {px4['udp']['s']:.1f} s ({px4['udp_rejected']} "
                 f"rejected), TCP {px4['tcp']['sent']} frames in {px4['tcp']['s']:.1f} s ({px4['tcp_rejected']} "
                 f"rejected, {px4['tcp']['read_bytes']} bytes answered)")
    for e in (*pair["errors"], *px4["errors"]):
        lines.append(f"  error     {e}")
    lines.append("  checks    " + ", ".join(f"{k}: {'ok' if v else 'FAILED'}" for k, v in r["checks"].items()))
    return "\n".join(lines)
