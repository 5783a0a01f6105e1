"""The fcu's Zenoh publisher (DESIGN 6): quadsitl/<sysid>/fcu/* at a rate of sim time, the
liveliness token and the parameters queryable. Keys and payloads: contract/monitoring.py.
Puts use CongestionControl.DROP and run on a BackgroundPublisher's thread: the control loop
only builds the payloads when a sample is due (plain values: a copy at the sampled sim time)
and queues them (bounded, drop-oldest, counted), so JSON and Zenoh never delay a step; the
queryable answers from an immutable snapshot replaced at each publication."""

from __future__ import annotations

from dataclasses import dataclass, field

from contract.monitoring import (
    BackgroundPublisher,
    QueuedPublishing,
    ZenohOptions,
    adaptation_payload,
    control_payload,
    dumps,
    estimator_payload,
    key,
    params_payload,
    tracking_payload,
)


@dataclass
class FcuMonitor(QueuedPublishing):
    """Publishes the fcu's adaptation states at ``rate_hz`` of sim time. ``config`` follows
    the core's (a PARAM_SET replaces it), so the queryable and ``mass_law`` are live."""

    session: object
    opts: ZenohOptions
    config: object
    published: int = 0
    health: object = None  # () -> dict of counters and states (the service's), published at 1 Hz
    estimator: object = None  # () -> EstimatorStatus or None (sensor mode only), published with the rest
    queue_len: int = 256  # samples (one per publication) waiting for the publisher thread at most
    threaded: bool = True  # False: publish right after the step (a loop on wall-clock deadlines)
    _next_us: int = 0
    _next_health_us: int = 0
    _snapshot: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        import zenoh

        s, sid = self.session, self.opts.sysid
        kw = {"encoding": zenoh.Encoding.APPLICATION_JSON, "congestion_control": zenoh.CongestionControl.DROP}
        self._pubs = {name: s.declare_publisher(key(sid, "fcu", name), **kw)
                      for name in ("adaptation", "tracking", "control", "health", "estimator")}
        self._token = s.liveliness().declare_token(key(sid, "fcu", "alive"))
        self._period_us = round(1e6 / self.opts.rate_hz)
        self._snapshot = {"params": params_payload(self.config), "latest": {}}
        self._queryable = s.declare_queryable(key(sid, "fcu", "params"), self._on_query)
        self._bg = BackgroundPublisher("fcu", maxlen=self.queue_len, threaded=self.threaded)

    def _on_query(self, query) -> None:  # runs on a zenoh thread: reads one immutable snapshot
        import zenoh

        query.reply(query.key_expr, dumps(self._snapshot), encoding=zenoh.Encoding.APPLICATION_JSON)

    def reset(self) -> None:
        self._next_us = 0
        self._next_health_us = 0

    def step(self, core, time_usec: int) -> None:
        """After each control step: publish when the next sample of sim time is due."""
        if self.health is not None and time_usec >= self._next_health_us:
            self._next_health_us = time_usec - time_usec % 1_000_000 + 1_000_000
            self._bg.submit([(self._pubs["health"], {"time_usec": time_usec, "t_s": time_usec * 1e-6, **self.health()})])
        if time_usec < self._next_us:
            return
        self._next_us = time_usec - time_usec % self._period_us + self._period_us
        st = core.status()
        if core.config is not self.config:  # a PARAM_SET since: the live config, not the start-up one
            self.config = core.config
            self._snapshot = {"params": params_payload(self.config), "latest": self._snapshot["latest"]}
        msgs = {
            "adaptation": adaptation_payload(st, self.config, core.inertia_id_status(),
                                             core.sweep_running(time_usec), _mass(core)),
            "tracking": tracking_payload(st, core.last_state),
            "control": control_payload(st),
        }
        est = self.estimator() if self.estimator is not None else None
        if est is not None:
            msgs["estimator"] = estimator_payload(est, time_usec)
        self._bg.submit([(self._pubs[name], payload) for name, payload in msgs.items()])
        self._snapshot = {"params": self._snapshot["params"], "latest": msgs}
        self.published += 1

    def close(self) -> None:
        self.stop()
        for undeclare in (self._queryable, self._token, *self._pubs.values()):
            try:
                undeclare.undeclare()
            except Exception:  # noqa: BLE001 - closing is best effort; the session closes anyway
                pass


def _mass(core):
    """The vehicle tick's mass since the last payload event (None without one)."""
    pm = getattr(core, "payload_mass", None)
    return pm.estimate() if pm is not None else None
