"""Socket errors in the I/O shells: counted, said at a bounded rate, never silenced
(contract.iolog.ErrorLog; the fcu's ground socket as the example)."""

from __future__ import annotations

from contract.iolog import ErrorLog
from fcu.service import GroundProtocol


def test_errors_are_counted_and_logged_first_then_once_per_interval():
    lines, now = [], [0.0]
    log = ErrorLog(lines.append, "fcu: x", first=3, every_s=10.0, clock=lambda: now[0])
    # WHEN 1000 errors of one kind come in 5 s, then one more 10 s after the third
    for _ in range(1000):
        log.note("send failed", OSError(111, "Connection refused"))
        now[0] += 0.005
    now[0] = 10.1
    log.note("send failed", OSError(111, "Connection refused"))
    # THEN all are counted; three lines, then one saying how many came since
    assert log.counts == {"send failed": 1001} and log.total == 1001
    assert len(lines) == 4, lines
    assert lines[2].endswith("(further ones are counted, one line per 10 s)")
    assert "(998 since the last line, 1001 in all)" in lines[3]
    # ... each kind on its own budget
    log.note("socket error", OSError("unreachable"))
    assert len(lines) == 5 and log.counts["socket error"] == 1


class _RefusingTransport:
    def sendto(self, data, addr):
        raise ConnectionRefusedError(111, "Connection refused")


def test_the_ground_socket_counts_a_refused_send_instead_of_passing_on_it():
    proto = GroundProtocol(link=None)
    proto.connection_made(_RefusingTransport())
    proto.send([(b"x", ("127.0.0.1", 14550))] * 50)
    proto.error_received(ConnectionRefusedError(111, "Connection refused"))
    assert proto.socket_errors.counts == {"send to 127.0.0.1:14550 failed": 50, "socket error": 1}


def test_the_wall_clock_period_errors_are_a_bounded_histogram():
    import numpy as np

    from fcu.service import PeriodErrors

    rng = np.random.default_rng(3)
    errs = np.abs(rng.normal(0.0, 20e-6, 200_000))  # 200 000 periods, ~20 us spread
    pe = PeriodErrors()
    for e in errs:
        pe.add(float(e))
    us = np.sort(errs * 1e6)
    # the same quantiles as the sorted list's, to the 1 us bin; memory fixed whatever the count
    assert pe.count == len(errs) and pe.hist.nbytes == (PeriodErrors.BINS + 1) * 8
    for q in (0.5, 0.99):
        assert pe.quantile_us(q) == np.floor(us[int(q * len(us))])
    assert pe.max_us == us[-1] and abs(pe.total_us / pe.count - us.mean()) < 1e-6
    assert "periods of 1000 us, start error p50" in pe.report(1000)


class _Boom:
    """A sans-I/O core that raises on every datagram (a bug the shell must survive)."""

    now_us = 0
    link_lost = False
    last_time_usec = None

    class stats:  # noqa: N801 - the attributes SimProtocol reads
        steps = duplicates = stale = 0

    def datagram_received(self, *args, **kw):
        raise ValueError("boom")

    def received(self, *args, **kw):
        raise ValueError("boom")

    def hello(self):
        return b"hello"


class _Sent:
    def __init__(self):
        self.sent = []

    def sendto(self, data, addr):
        self.sent.append((data, addr))


def test_every_datagram_shell_counts_a_failing_handler_and_logs_it_at_a_bounded_rate(capsys):
    # GIVEN the fcu's three UDP shells on one standard (contract.iolog.DatagramShell), each
    # over a core that raises on every datagram
    from fcu.px4_sim_service import _Px4Datagrams
    from fcu.service import SimProtocol

    for proto in (GroundProtocol(_Boom()), SimProtocol(_Boom()), _Px4Datagrams(_Boom(), None)):
        proto.connection_made(_Sent())
        # WHEN 500 datagrams come in
        for _ in range(500):
            proto.datagram_received(b"\xfd\x00", ("127.0.0.1", 5000))
        # THEN none escaped: each is counted, three are said, the rest wait for the next line
        assert proto.errors == 500 and proto.handler_errors.total == 500, type(proto)
    said = [line for line in capsys.readouterr().err.splitlines() if "error handling a datagram" in line]
    assert len(said) == 9 and all("ValueError('boom')" in line for line in said), said
