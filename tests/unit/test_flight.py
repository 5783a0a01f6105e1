import dataclasses

import numpy as np

from contract.frames import VehicleState
from fcu.config import practical_preset
from fcu.core.trajectory import Hold, PaperTrajectory
from fcu.flight import FlightCore

LEVEL = VehicleState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class CountingReference:
    def __init__(self):
        self.times = []
        self.inner = PaperTrajectory()

    def sample(self, t_s):
        self.times.append(t_s)
        return self.inner.sample(t_s)


def test_outer_loop_runs_at_its_own_rate():
    cfg = dataclasses.replace(practical_preset(), inner_rate_hz=500.0, outer_rate_hz=100.0)
    core, ref = FlightCore(cfg), CountingReference()
    for k in range(50):  # 0.1 s at the 500 Hz control period
        core.step(LEVEL, k * 2000, ref)
    assert np.allclose(ref.times, [0.01 * i for i in range(10)])


def test_delay_steps_shift_the_output_by_whole_periods():
    base = dataclasses.replace(practical_preset(), delay_steps=0)
    delayed = dataclasses.replace(base, delay_steps=2)
    a, b = FlightCore(base), FlightCore(delayed)
    ref = PaperTrajectory()
    out_a, out_b = [], []
    for k in range(30):
        # a state that changes, so commands differ from step to step
        s = VehicleState((0.0, 0.0, 1e-4 * k), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        out_a.append(a.step(s, k * 1000, ref).motor_thrust_n)
        out_b.append(b.step(s, k * 1000, ref).motor_thrust_n)
    assert out_b[2:] == out_a[:-2]
    assert out_b[0] == out_b[1] == out_a[0]  # before the line fills: the first command, held
    assert len(set(out_a)) > 20


def test_frozen_adaptation_holds_every_estimate():
    core = FlightCore(practical_preset())
    core.set_adaptation_frozen(True)
    before = core.status()
    s = VehicleState((0.0, 0.0, -0.5), (0.0, 0.0, -0.2), (0.1, -0.1, 0.2), (0.5, -0.3, 0.2))
    for k in range(100):
        core.step(s, k * 1000, Hold())
    after = core.status()
    assert after.thrust_law.mass_est_kg == before.thrust_law.mass_est_kg
    assert after.rate_law.w3_hat_kgm2 == before.rate_law.w3_hat_kgm2
    assert after.rate_law.w2_hat_radps2 == before.rate_law.w2_hat_radps2
