"""`quadsitl log convert RUN_DIR`: a run's flight table (flight.csv, the `quadsitl paper`
columns) as a ULog file, for PX4's log tools (Flight Review, PlotJuggler, pyulog's
ulog_info / ulog2csv).

The topics of the live logs (fcu.logger's and sim.truth_log's schemas, so a converted run and
a flown one read alike), in NED/FRD (contract.frames does every conversion), one sample per
control period, NaN in the fields the table does not hold (the estimate's velocity and
heading, the normalised thrust):

- ``vehicle_local_position`` (x, y, z, xy_valid, z_valid): the position the fcu flew on (the
  estimate on sensors; invalid until the estimator has a state);
- ``vehicle_local_position_setpoint`` (x, y, z, yaw);
- ``vehicle_attitude_setpoint`` (q_d), ``vehicle_rates_setpoint`` (roll, pitch, yaw);
- the truth, as PX4 SITL logs it: ``vehicle_local_position_groundtruth`` (x, y, z, heading),
  ``vehicle_attitude_groundtruth`` (q), ``vehicle_angular_velocity_groundtruth`` (xyz);
  on the exact state (no sensors) the fcu flew the truth, so ``vehicle_attitude`` and
  ``vehicle_angular_velocity`` are written too;
- quadsitl's own: ``quadsitl_adaptation`` (m̂, ŵ1, ŵ2, ŵ3, the mass since the last payload
  event and its σ), ``quadsitl_payload_truth`` (the true mass, w1, w2, inertia),
  ``quadsitl_wrench`` (thrust N, torques N m FRD), ``quadsitl_motors`` and
  ``quadsitl_motors_delivered`` (commanded and delivered thrust per motor, N, quad-X order).

PX4's thrust and torque setpoints and actuator_motors are normalised to the airframe's
limits, which the table does not hold: they are not written rather than guessed.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from contract.csvlog import read_array
from contract.frames import euler_zup_to_ned, flu_to_frd, pos_zup_to_ned, quat_from_euler
from contract.ulog import ULogWriter, write_info
from fcu.logger import TOPICS as FCU_TOPICS
from sim.truth_log import TRUTH_TOPICS

F32_REL = 1e-6  # float32's rounding (2^-24 = 6e-8) with room: mocap's 1 mm noise is far above it

# the live logs' schemas (fcu --ulog, sim --ulog), so a converted run and a flown one have the
# same topics; what the table does not hold (velocities, the normalised setpoints) is NaN
_NAMES = ("vehicle_local_position", "vehicle_local_position_setpoint", "vehicle_attitude_setpoint",
          "vehicle_rates_setpoint", "vehicle_attitude", "vehicle_angular_velocity", "quadsitl_adaptation",
          "quadsitl_wrench", "quadsitl_motors")
TOPICS = {**{name: FCU_TOPICS[name] for name in _NAMES},
          **{name: TRUTH_TOPICS[name] for name in ("vehicle_local_position_groundtruth", "vehicle_attitude_groundtruth",
                                                    "vehicle_angular_velocity_groundtruth", "quadsitl_payload_truth",
                                                    "quadsitl_motors_delivered")}}
TRUTH_ONLY = ("vehicle_attitude", "vehicle_angular_velocity")  # written only on the exact state


class ConvertError(ValueError):
    """A run directory or table the converter cannot read."""


def flight_table(run: str | Path) -> tuple[Path, dict[str, np.ndarray]]:
    """The flight table of ``run`` (a directory with flight.csv, or a CSV) as columns."""
    path = Path(run)
    if path.is_dir():
        path = path / "flight.csv"
    if not path.is_file():
        raise ConvertError(f"{run}: no flight table (flight.csv in a run directory, or a CSV file)")
    try:
        header, arr = read_array(str(path))
    except (ValueError, OSError, StopIteration) as exc:
        raise ConvertError(f"{path}: not a flight table ({exc})") from None
    cols = {name: arr[:, k] for k, name in enumerate(header)}
    missing = [c for c in ("t_s", "x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad") if c not in cols]
    if missing or len(arr) == 0:
        raise ConvertError(f"{path}: not a flight table (missing {missing or 'rows'})")
    return path, cols


def _col(cols, name, n):
    return cols.get(name, np.full(n, math.nan))


def _quat_ned(phi, theta, psi) -> tuple[float, float, float, float]:
    return quat_from_euler(euler_zup_to_ned((phi, theta, psi)))


def convert(run: str | Path, out: str | Path | None = None) -> Path:
    """Write the ULog of ``run``'s flight table (default: beside it, flight.ulg); its path."""
    path, c = flight_table(run)
    dest = Path(out) if out is not None else path.with_suffix(".ulg")
    n = len(c["t_s"])
    g = lambda name: _col(c, name, n)  # noqa: E731
    est = [g("x_m_est"), g("y_m_est"), g("z_m_est")]
    # on the exact state the fcu flew the truth through ODOMETRY's float32: equal to its rounding
    truth_mode = all(np.allclose(e, c[k], rtol=F32_REL, atol=F32_REL, equal_nan=False)
                     for e, k in zip(est, ("x_m", "y_m", "z_m"), strict=True))
    t_us = np.rint(c["t_s"] * 1e6).astype(np.int64)
    with ULogWriter(dest, start_us=int(t_us[0])) as log:
        for name, fields in TOPICS.items():
            if name not in TRUTH_ONLY or truth_mode:
                log.add_format(name, fields)
        _info(log, path, truth_mode)
        ids = {name: log.subscribe(name) for name in TOPICS if name not in TRUTH_ONLY or truth_mode}
        for k in range(n):
            _write_row(log, ids, int(t_us[k]), {name: float(col[k]) for name, col in c.items()},
                       [float(e[k]) for e in est])
    return dest


def _info(log: ULogWriter, path: Path, truth_mode: bool) -> None:
    write_info(log, sys_uuid=f"quadsitl:{path.resolve().parent.name}",
               extra={"quadsitl_source": str(path), "quadsitl_state": "truth" if truth_mode else "estimate"})


def _write_row(log: ULogWriter, ids: dict, t: int, r: dict, est: list[float]) -> None:
    def v(name):
        return r.get(name, math.nan)

    w, nan = log.write, math.nan
    pos_ok = all(math.isfinite(e) for e in est)
    heading = euler_zup_to_ned((v("phi_rad"), v("theta_rad"), v("psi_rad")))[2]
    # the table holds the estimate's position, not its velocity or heading
    w(ids["vehicle_local_position"], t, *pos_zup_to_ned(tuple(est)), nan, nan, nan, nan, pos_ok, pos_ok, False, False)
    sp = pos_zup_to_ned((v("x_m_d"), v("y_m_d"), v("z_m_d")))
    att_d = euler_zup_to_ned((v("phi_rad_d"), v("theta_rad_d"), v("psi_rad_d")))
    no_thrust = (nan, nan, nan)  # normalised by the airframe's limits, which the table does not hold
    w(ids["vehicle_local_position_setpoint"], t, *sp, att_d[2])
    w(ids["vehicle_attitude_setpoint"], t, quat_from_euler(att_d), no_thrust)
    w(ids["vehicle_rates_setpoint"], t, *flu_to_frd((v("p_radps_d"), v("q_radps_d"), v("r_radps_d"))), no_thrust)
    w(ids["vehicle_local_position_groundtruth"], t, *pos_zup_to_ned((v("x_m"), v("y_m"), v("z_m"))), nan, nan, nan,
      heading)
    q = _quat_ned(v("phi_rad"), v("theta_rad"), v("psi_rad"))
    rates = flu_to_frd((v("p_radps"), v("q_radps"), v("r_radps")))
    w(ids["vehicle_attitude_groundtruth"], t, q)
    w(ids["vehicle_angular_velocity_groundtruth"], t, rates)
    if "vehicle_attitude" in ids:
        w(ids["vehicle_attitude"], t, q)
        w(ids["vehicle_angular_velocity"], t, rates)
    w(ids["quadsitl_adaptation"], t, v("mass_est_kg"), [v(f"w1_hat_{a}") for a in "pqr"],
      [v(f"w2_hat_{a}") for a in "pqr"], [v(f"w3_hat_{a}") for a in "pqr"], v("mass_seg_kg"),
      v("mass_seg_std_kg"))
    w(ids["quadsitl_payload_truth"], t, v("mass_true_kg"), [v(f"w1_true_{a}") for a in "pqr"],
      [v(f"w2_true_{a}") for a in "pqr"], [v(f"inertia_true_{a}") for a in "pqr"])
    w(ids["quadsitl_wrench"], t, v("u_n"), flu_to_frd((v("tau_p_nm"), v("tau_q_nm"), v("tau_r_nm"))))
    w(ids["quadsitl_motors"], t, [v(f"motor{i}_cmd_n") for i in range(1, 5)])
    w(ids["quadsitl_motors_delivered"], t, [v(f"motor{i}_n") for i in range(1, 5)])


def join_ulogs(out: Path, names: list[str], who: str) -> list[str]:
    """Each vehicle's fcu<name>.ulg and sim<name>.ulg (its latest flight) joined into
    vehicle<name>.ulg (contract.ulog.merge: the flight log with the truth beside it); the
    files written. A pair that cannot be joined (a process killed before its log began) is
    said on stderr (as ``who``) and skipped; the two logs stay as they are."""
    from contract.ulog import ULogError, merge

    written = []
    for name in names:
        fcu, sim, dest = out / f"fcu{name}.ulg", out / f"sim{name}.ulg", out / f"vehicle{name}.ulg"
        if not (fcu.is_file() and sim.is_file()):
            continue
        try:
            merge([fcu, sim], dest)
        except (ULogError, OSError) as exc:
            print(f"{who}: {dest.name} not written: {exc}", file=sys.stderr, flush=True)
            continue
        written.append(str(dest))
    return written


def cmd_log(args) -> int:
    """`quadsitl log convert RUN_DIR [--out FILE]`, `quadsitl log merge A.ulg B.ulg --out FILE`."""
    if args.action == "merge":
        return _cmd_merge(args)
    if len(args.inputs) != 1:
        print(f"quadsitl log convert: one run directory or flight CSV, got {len(args.inputs)}")
        return 2
    try:
        dest = convert(args.inputs[0], args.out)
    except ConvertError as exc:
        print(f"quadsitl log convert: {exc}")
        return 2
    print(f"wrote {dest}")
    return 0


def _cmd_merge(args) -> int:
    from contract.ulog import ULogError, merge

    if args.out is None or len(args.inputs) < 2:
        print("quadsitl log merge: give two or more .ulg files and --out FILE")
        return 2
    try:
        n = merge(args.inputs, args.out)
    except (ULogError, OSError) as exc:
        print(f"quadsitl log merge: {exc}")
        return 2
    print(f"wrote {args.out} ({n} messages from {len(args.inputs)} files)")
    return 0
