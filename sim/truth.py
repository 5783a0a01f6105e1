"""The sim's Zenoh publisher: quadsitl/<sysid>/sim/truth (contract/monitoring.py) at a rate
of sim time: what the fcu never sees, for evaluation."""

from __future__ import annotations

import json

from contract.monitoring import ZenohOptions, key, truth_payload


class TruthPublisher:
    """The sim's side: quadsitl/<sysid>/sim/truth at ``rate_hz`` of sim time."""

    def __init__(self, session, opts: ZenohOptions) -> None:
        import zenoh

        self._pub = session.declare_publisher(
            key(opts.sysid, "sim", "truth"), encoding=zenoh.Encoding.APPLICATION_JSON,
            congestion_control=zenoh.CongestionControl.DROP)
        self._period_us = round(1e6 / opts.rate_hz)
        self._next_us = 0
        self.published = 0

    def step(self, sim) -> None:
        t = sim.time_usec
        if t < self._next_us:
            return
        self._next_us = t - t % self._period_us + self._period_us
        self._pub.put(json.dumps(truth_payload(sim.truth(), sim.state())))
        self.published += 1

    def close(self) -> None:
        try:
            self._pub.undeclare()
        except Exception:  # noqa: BLE001
            pass
