"""The Zenoh monitoring plane's contract (DESIGN 6): session options, key expressions, payload
schemas. The fcu's publisher is fcu/links/zenoh_link.py, the sim's sim/truth.py.

Keys (``<sysid>`` is the MAVLink system id):
    quadsitl/<sysid>/fcu/adaptation   m_hat, w1_hat, w2_hat, w3_hat and their status
    quadsitl/<sysid>/fcu/tracking     setpoint, measured state, errors
    quadsitl/<sysid>/fcu/control      u, tau, motor commands
    quadsitl/<sysid>/fcu/health       1 Hz: rejected packets per link, sim lost, failsafe, mode
    quadsitl/<sysid>/fcu/alive        liveliness token, while the fcu runs
    quadsitl/<sysid>/fcu/params       queryable: the current parameters and latest states
    quadsitl/<sysid>/sim/truth        true mass, inertia, w1, w2 and the state (the sim)
Payloads are flat JSON objects (encoding application/json); every field carries its unit
in its name (zup/FLU frames, SI) and ``time_usec`` is the sim time of the sample. Puts use
CongestionControl.DROP, and they run off the control loop: the loop builds the payloads
(plain floats, bools and strings: a copy of the values at the sampled sim time) only when a
sample is due and hands them to a ``BackgroundPublisher``, whose thread serialises and puts
them; its queue is bounded and drops the oldest when full (counted). The queryable answers
from an immutable snapshot replaced at each publication, so its zenoh-thread callback
shares no mutable state with the loop.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json
import math
import sys
import threading
from dataclasses import dataclass

import orjson

ROOT = "quadsitl"


def dumps(payload) -> bytes:
    """A payload as JSON (orjson: 2 us a sample where json.dumps took 33 on the publisher thread, so
    it holds the GIL the control loop waits for that much less; a non-finite float is null,
    valid JSON for any subscriber, where json.dumps would write NaN)."""
    return orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY)


def key(sysid: int, *parts: str) -> str:
    return "/".join((ROOT, str(sysid), *parts))


@dataclass(frozen=True, slots=True)
class ZenohOptions:
    enabled: bool = True
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast: bool = False
    rate_hz: float = 50.0
    sysid: int = 1

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router"):
            raise ValueError(f"zenoh mode must be peer, client or router, got {self.mode!r}")
        if not self.rate_hz > 0:
            raise ValueError("zenoh rate must be > 0")


DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_zenoh_arguments(parser, *, listen_default: tuple[str, ...] = (),
                        connect_default: tuple[str, ...] = ()) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--no-zenoh", action="store_true",
                   help="no Zenoh session at all (default: a session, as the options below set it)")
    g.add_argument("--zenoh-mode", default="peer", choices=["peer", "client", "router"],
                   help="the session's Zenoh mode (default %(default)s)")
    g.add_argument("--zenoh-listen", action="append", default=None,
                   help=f"endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; default {list(listen_default)})")
    g.add_argument("--zenoh-connect", action="append", default=None,
                   help=f"endpoint to connect to (repeatable; default {list(connect_default)})")
    g.add_argument("--zenoh-multicast", action="store_true", help="enable multicast scouting (default: off)")
    g.add_argument("--zenoh-rate", type=float, default=50.0,
                   help="publication rate, Hz of sim time (default %(default)s Hz)")
    parser.set_defaults(_zenoh_listen_default=listen_default, _zenoh_connect_default=connect_default)


def options_from_args(args, sysid: int = 1) -> ZenohOptions:
    # a client listens on nothing unless asked: its default listen port would be the router's
    # when both run on one host (a client session reaches its router, it takes no connections)
    listen_default = () if args.zenoh_mode == "client" else args._zenoh_listen_default
    listen = args.zenoh_listen if args.zenoh_listen is not None else list(listen_default)
    connect = args.zenoh_connect if args.zenoh_connect is not None else list(args._zenoh_connect_default)
    return ZenohOptions(enabled=not args.no_zenoh, mode=args.zenoh_mode, listen=tuple(listen),
                        connect=tuple(connect), multicast=args.zenoh_multicast,
                        rate_hz=args.zenoh_rate, sysid=sysid)


def open_session(opts: ZenohOptions):
    """A session configured explicitly: mode, endpoints, multicast scouting off unless asked.
    The caller closes it (in ``finally``)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(opts.mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(opts.multicast))
    if opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(opts.listen)))
    conf.insert_json5("scouting/delay", "0")  # no multicast to wait for: open at once
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
        # keep trying a peer that is not up yet, every 0.1 to 0.5 s (the default backs off
        # to seconds, which a short run never reaches)
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5("connect/exit_on_failure", "false")
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}))
    return zenoh.open(conf)


# --- publishing off the control loop ---------------------------------------------------
class BackgroundPublisher:
    """Serialises and puts samples on its own thread, so the control loop never waits for
    JSON or for Zenoh. ``submit(batch)`` takes a list of ``(publisher, payload dict)`` (one
    sample of sim time) and returns at once: the queue holds at most ``maxlen`` batches and
    drops the oldest when full (``dropped`` counts the payloads lost that way). A put or
    serialisation error is counted (``put_errors``) and logged once, never raised into the
    loop. The thread wakes every ``flush_s`` of wall time and publishes all that is queued
    (batches: the loop never pays for waking it, nor the thread for each sample).
    ``stop(timeout_s)`` drains what is queued and ends the thread within that time (what is
    still queued then is counted in ``dropped``). ``threaded=False`` publishes in ``submit``
    (no thread; the same counting): for a loop on wall-clock deadlines, where the work is
    better done right after its step than by a thread waking across its next deadline."""

    def __init__(self, name: str, maxlen: int = 256, log=None, flush_s: float = 0.02,
                 threaded: bool = True) -> None:
        self._q: collections.deque = collections.deque()
        self.maxlen = maxlen
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = False
        self._log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.name = name
        self.flush_s = flush_s
        self.submitted = 0  # batches handed over
        self.published = 0  # batches whose every put returned
        self.dropped = 0  # payloads dropped: the queue full (the oldest go), or left at stop
        self.put_errors = 0
        self.max_queued = 0
        self._thread = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name=f"{name}-publisher", daemon=True)
            self._thread.start()

    def submit(self, batch: list) -> None:
        """From the control loop: never blocks (but for a lock held over one popleft)."""
        if self._thread is None:
            self.submitted += 1
            self._publish(batch)
            return
        with self._lock:
            q = self._q
            if len(q) >= self.maxlen:
                self.dropped += len(q.popleft())
            q.append(batch)
            self.submitted += 1
            if len(q) > self.max_queued:
                self.max_queued = len(q)

    def _next(self):
        with self._lock:
            return self._q.popleft() if self._q else None

    def _run(self) -> None:
        while True:
            self._wake.wait(self.flush_s)  # set only by stop()
            # no time.sleep(0) between payloads: each is a GIL hand-off that preempts the
            # control loop (8,300 involuntary switches of the fcu's loop in 8 s of lockstep
            # with it, 450 without) and costs the thread five times the CPU; a batch (four
            # payloads, about 20 us) holds the loop back less than those switches do
            while (batch := self._next()) is not None:
                self._publish(batch)
            if self._stopping:
                return

    def _publish(self, batch: list) -> None:
        ok = True
        for pub, payload in batch:
            try:
                pub.put(dumps(payload))
            except Exception as exc:  # noqa: BLE001 - counted and logged once; the loop flies on
                ok = False
                self.put_errors += 1
                if self.put_errors == 1:
                    self._log(f"{self.name}: ERROR: zenoh put failed ({exc!r}); counting further "
                              "errors without logging them")
        self.published += ok

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Drain and end the thread; True if it ended within ``timeout_s``. Idempotent."""
        if self._thread is None:
            return True
        self._stopping = True
        self._wake.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            with self._lock:
                left = sum(len(b) for b in self._q)
                self._q.clear()
                self.dropped += left
            self._log(f"{self.name}: ERROR: the zenoh publisher did not drain in {timeout_s:g} s "
                      f"({left} samples left unpublished)")
            return False
        return True

    def stats(self) -> dict:
        return {"submitted": self.submitted, "published": self.published, "dropped": self.dropped,
                "put_errors": self.put_errors, "max_queued": self.max_queued}


class QueuedPublishing:
    """What a publisher with a BackgroundPublisher (``self._bg``) shows its process: the
    samples dropped and the put errors (for the stop statistics), and a bounded stop."""

    _bg: BackgroundPublisher

    @property
    def dropped(self) -> int:
        return self._bg.dropped

    @property
    def put_errors(self) -> int:
        return self._bg.put_errors

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Drain the queued samples and end the publisher thread (bounded; idempotent)."""
        return self._bg.stop(timeout_s)


# --- payloads (pure) -------------------------------------------------------------------
@functools.cache
def _names(prefix: str, axes: str, unit: str) -> tuple[str, ...]:
    suffix = f"_{unit}" if unit else ""
    return tuple(f"{prefix}_{a}{suffix}" for a in axes)


def _axes(prefix: str, v, unit: str = "") -> dict:
    return dict(zip(_names(prefix, "pqr", unit), map(float, v), strict=True))


def _xyz(prefix: str, v, unit: str) -> dict:
    return dict(zip(_names(prefix, "xyz", unit), map(float, v), strict=True))


def adaptation_payload(status, config, inertia_id=None, sweep=None, mass=None) -> dict:
    """The adaptation states; with ``inertia_id`` (the inertia identifier's status, when it
    is on) whether it fits each axis now and the excitation it measures, and ``sweep_axis``:
    the axis a system-identification sweep (``sweep``, fcu.config.Sweep) excites, or null;
    with ``mass`` (fcu.core.payload_mass.MassEstimate) the mass since the last payload event
    and its std (null before a measurement)."""
    th, rl = status.thrust_law, status.rate_law
    out = {
        "time_usec": status.time_usec, "t_s": status.time_usec * 1e-6,
        "controller": config.controller, "mass_law": config.thrust.mass_law,
        "mass_est_kg": float(th.mass_est_kg), "mass_at_bound": bool(th.at_bound),
        **_axes("w1_hat", rl.w1_hat), **_axes("w2_hat", rl.w2_hat_radps2, "radps2"),
        **_axes("w3_hat", rl.w3_hat_kgm2, "kgm2"),
        **{f"w3_at_bound_{a}": bool(b) for a, b in zip("pqr", rl.w3_at_bound, strict=True)},
        "frozen": bool(th.frozen or rl.frozen),
        "sweep_axis": None if sweep is None else sweep.axis,
    }
    if inertia_id is not None:
        out.update({f"w3_identifying_{a}": bool(b) for a, b in zip("pqr", inertia_id.identifying, strict=True)})
        out.update(_axes("w3_excitation", inertia_id.excitation_radps2, "radps2"))
    if mass is not None:
        out.update({
            "mass_segment_kg": _finite(mass.mass_kg), "mass_segment_std_kg": _finite(mass.std_kg),
            "mass_segment_since_s": float(mass.since_event_s), "mass_segment_start_s": float(mass.event_t_s),
            "mass_events": int(mass.events), "mass_event_detected": bool(mass.detected),
            "mass_disturbance_std_rel": float(mass.disturbance_std_rel),
            "mass_disturbance_tau_s": float(mass.disturbance_tau_s)})
    return out


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def tracking_payload(status, state) -> dict:
    ref, tgt = status.reference, status.attitude_target
    out = {"time_usec": status.time_usec, "t_s": status.time_usec * 1e-6}
    out.update(_xyz("pos_d", ref.pos_zup_m, "zup_m"))
    out.update({f"{n}_d_zup_rad": float(x) for n, x in zip(("phi", "theta", "psi"), tgt.euler_zup_rad, strict=True)})
    out.update(_axes("rate_d", status.rate_d_flu_radps, "flu_radps"))
    if state is not None:
        out.update(_xyz("pos", state.pos_zup_m, "zup_m"))
        out.update(_xyz("vel", state.vel_zup_mps, "zup_mps"))
        out.update({f"{n}_zup_rad": float(x) for n, x in zip(("phi", "theta", "psi"), state.euler_zup_rad, strict=True)})
        out.update(_axes("rate", state.rate_flu_radps, "flu_radps"))
        out.update(_xyz("pos_err", [a - b for a, b in zip(state.pos_zup_m, ref.pos_zup_m, strict=True)], "zup_m"))
        out.update(_axes("rate_err", [a - b for a, b in zip(state.rate_flu_radps, status.rate_d_flu_radps, strict=True)], "flu_radps"))
    return out


def control_payload(status) -> dict:
    return {
        "time_usec": status.time_usec, "t_s": status.time_usec * 1e-6,
        "thrust_n": float(status.thrust_n), **_axes("torque", status.torque_flu_nm, "flu_nm"),
        **{f"motor{i + 1}_cmd_n": float(m) for i, m in enumerate(status.motor_thrust_n)},
        "saturated": bool(status.saturated),
    }


def estimator_payload(est, time_usec: int) -> dict:
    """The fcu's state estimator (sensor mode): its status (fcu.estimator.EstimatorStatus),
    NED/FRD as the filter keeps them; variances are the error covariance's diagonal."""
    since = est.time_since_fix_s
    return {
        "time_usec": time_usec, "t_s": time_usec * 1e-6,
        "initialised": bool(est.initialised), "healthy": bool(est.healthy),
        "delay_s": (est.time_usec - est.delayed_time_usec) * 1e-6,
        **_names_values("pos_var", "ned_m2", est.pos_var_ned_m2, "ned"),
        **_names_values("vel_var", "ned_m2ps2", est.vel_var_ned_m2ps2, "ned"),
        **_names_values("att_var", "frd_rad2", est.att_var_frd_rad2, "xyz"),
        **_names_values("accel_bias", "frd_mps2", est.accel_bias_frd_mps2, "xyz"),
        **_names_values("gyro_bias", "frd_radps", est.gyro_bias_frd_radps, "xyz"),
        **_names_values("innov_pos", "ned_m", est.innov_pos_ned_m, "ned"),
        **_names_values("innov_vel", "ned_mps", est.innov_vel_ned_mps, "ned"),
        **_names_values("innov_att", "frd_rad", est.innov_att_frd_rad, "xyz"),
        "innov_baro_m": float(est.innov_baro_m), "test_ratio_pos": float(est.test_ratio_pos),
        "time_since_fix_s": None if since == float("inf") else float(since),
        "fixes_fused": int(est.fixes_fused), "fixes_rejected": int(est.fixes_rejected),
        "fixes_late": int(est.fixes_late), "position_resets": int(est.position_resets),
        "accel_clipped_samples": int(est.accel_clipped_samples),
        "innov_mag_heading_rad": float(est.innov_mag_heading_rad), "mag_fused": int(est.mag_fused),
        "xy_valid": bool(est.xy_valid), "z_valid": bool(est.z_valid), "dead_reckoning": bool(est.dead_reckoning),
        "gps_checks_passed": bool(est.gps_checks_passed), "gps_fixes_failed_checks": int(est.gps_fixes_failed_checks),
        "baro_bias_m": float(est.baro_bias_m), "baro_fused": int(est.baro_fused),
        "output_offset_m": float(est.output_offset_m),
        **({} if est.origin_ned_m is None else _names_values("origin", "ned_m", est.origin_ned_m, "ned")),
    }


def _names_values(prefix: str, unit: str, v, axes: str) -> dict:
    return dict(zip((f"{prefix}_{a}_{unit}" for a in axes), map(float, v), strict=True))


def params_payload(config) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def truth_payload(truth, state) -> dict:
    """The sim's truth and state (zup/FLU, SI)."""
    return {
        "time_usec": truth.time_usec, "t_s": truth.time_usec * 1e-6,
        "mass_kg": float(truth.mass_kg), **_axes("inertia", truth.inertia_kgm2, "kgm2"),
        **_axes("w1", truth.w1), **_axes("w2", truth.w2_radps2, "radps2"),
        **_xyz("pos", state.pos_zup_m, "zup_m"), **_xyz("vel", state.vel_zup_mps, "zup_mps"),
        **{f"{n}_zup_rad": float(x) for n, x in zip(("phi", "theta", "psi"), state.euler_zup_rad, strict=True)},
        **_axes("rate", state.rate_flu_radps, "flu_radps"),
        "on_ground": bool(truth.on_ground),
    }
