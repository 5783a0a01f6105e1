"""Zenoh tools: `quadsitl watch`, `quadsitl record`, `quadsitl plot`.

Subscriber callbacks run on zenoh threads; they only hand samples to a bounded queue that
the main thread drains (a full queue drops and counts, it never blocks zenoh). Sessions are
closed in ``finally``: an open session with a callback subscriber hangs interpreter exit.
"""

from __future__ import annotations

import csv
import json
import queue
import signal
import sys
import time
from pathlib import Path

from contract.monitoring import ROOT, open_session

_ALIVE = "alive"


class Feed:
    """Samples of quadsitl/<sysid>/** and the fcu's liveliness, through a bounded queue."""

    def __init__(self, opts, sysid: str = "*", maxsize: int = 10_000) -> None:
        self.q: queue.Queue = queue.Queue(maxsize=maxsize)
        self.dropped = 0
        self.session = open_session(opts)
        self._subs = []
        try:
            self._subs.append(self.session.declare_subscriber(f"{ROOT}/{sysid}/**", self._on_sample))
            self._subs.append(self.session.liveliness().declare_subscriber(
                f"{ROOT}/{sysid}/fcu/alive", self._on_alive, history=True))
        except BaseException:
            self.close()  # an open session with a subscriber hangs interpreter exit
            raise

    def _push(self, item) -> None:
        try:
            self.q.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _on_sample(self, sample) -> None:  # zenoh thread
        try:
            payload = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        self._push((str(sample.key_expr), payload))

    def _on_alive(self, sample) -> None:  # zenoh thread
        self._push((str(sample.key_expr), {_ALIVE: str(sample.kind).endswith("PUT")}))

    def get(self, timeout_s: float):
        try:
            return self.q.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self.session.close()


def _stopper(duration_s: float | None):
    flag = {"stop": False}

    def on_signal(signum, frame):
        flag["stop"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    end = time.monotonic() + duration_s if duration_s else float("inf")
    return lambda: flag["stop"] or time.monotonic() > end


def kind_of(key: str) -> str:
    """quadsitl/1/fcu/adaptation -> "adaptation"; .../sim/truth -> "truth"."""
    return key.rsplit("/", 1)[-1]


def sysid_of(key: str) -> int | None:
    """quadsitl/2/fcu/adaptation -> 2 (the vehicle); None for a key without one."""
    parts = key.split("/")
    return int(parts[1]) if len(parts) > 2 and parts[1].isdigit() else None


# --- record ------------------------------------------------------------------------------
def record(opts, out: Path, *, sysid: str = "*", duration_s: float | None = None,
           until_gone: bool = False, fmt: str | None = None, until_sim_s: float | None = None) -> dict:
    """Write every sample to JSONL (one object per line, with its key) or, for a .csv
    name, one CSV per key (<stem>-<kind>.csv). Returns counts. OSError if ``out`` cannot
    be written, raised before the Zenoh session is opened. ``until_sim_s``: stop once every
    key that carries a time_usec has had a sample at or past this sim time (s)."""
    fmt = fmt or ("csv" if out.suffix == ".csv" else "jsonl")
    counts: dict[str, int] = {}
    seen_alive = False
    files, writers = {}, {}
    # the output first: a path that cannot be written fails here, before any Zenoh session
    # (whose subscriber threads would keep the process alive past the exception)
    if fmt == "jsonl":
        jsonl = out.open("w")
    else:
        jsonl = None
        if not out.parent.is_dir():
            raise FileNotFoundError(2, "No such directory", str(out.parent))
    try:
        stop = _stopper(duration_s)
        feed = Feed(opts, sysid)
    except BaseException:
        if jsonl is not None:
            jsonl.close()
        raise

    until_us = None if until_sim_s is None else round(until_sim_s * 1e6)
    last_us: dict[str, int] = {}

    def reached() -> bool:
        return until_us is not None and bool(last_us) and min(last_us.values()) >= until_us

    def write(key: str, payload: dict) -> None:
        # every row says which vehicle (up --vehicles K: one file per kind, all vehicles)
        counts[key] = counts.get(key, 0) + 1
        t = payload.get("time_usec")
        if isinstance(t, int):
            last_us[key] = max(last_us.get(key, t), t)
        row = {"sysid": sysid_of(key), **payload}
        if jsonl is not None:
            jsonl.write(json.dumps({"key": key, **row}) + "\n")
            return
        kind = kind_of(key)
        if kind not in writers:
            files[kind] = (out.parent / f"{out.stem}-{kind}.csv").open("w", newline="")
            writers[kind] = csv.DictWriter(files[kind], fieldnames=list(row), extrasaction="ignore")
            writers[kind].writeheader()
        writers[kind].writerow(row)

    try:
        while not stop():
            item = feed.get(0.1)
            if item is None:
                continue
            key, payload = item
            if _ALIVE in payload:
                if payload[_ALIVE] and not seen_alive:
                    print(f"record: {key} is alive", flush=True)
                seen_alive |= payload[_ALIVE]
                if until_gone and seen_alive and not payload[_ALIVE]:
                    break
                continue
            write(key, payload)
            if reached():
                break
        # what is still queued when told to stop is written too: nothing received is lost
        while (item := feed.get(0.0)) is not None:
            if _ALIVE not in item[1]:
                write(*item)
    finally:
        feed.close()
        if jsonl is not None:
            jsonl.close()
        for f in files.values():
            f.close()
    return {"samples": counts, "dropped": feed.dropped}


# --- watch -------------------------------------------------------------------------------
def _row_fmt(v, fmt="{:+.4f}"):
    return fmt.format(v) if isinstance(v, int | float) else "-"


def _watch_tables(latest: dict, alive: dict):
    """One table per vehicle (sysid), each comparing that vehicle's estimates with its own
    truth."""
    from rich.console import Group
    from rich.text import Text

    if not latest:
        return Text("quadsitl: waiting for a vehicle")
    return Group(*(_watch_table(latest[s], alive.get(s), s) for s in sorted(latest, key=lambda v: (v is None, v))))


def _watch_table(latest: dict, alive: bool | None, sysid: int | None = None):
    from rich.table import Table

    ad, tr, tk, ct = (latest.get(k, {}) for k in ("adaptation", "truth", "tracking", "control"))
    t = ad.get("t_s", tr.get("t_s"))
    state = {None: "[yellow]waiting[/]", True: "[green]alive[/]", False: "[red]gone[/]"}[alive]
    table = Table(title=f"quadsitl  vehicle {sysid if sysid is not None else '?'}  fcu {state}  "
                        f"t = {_row_fmt(t, '{:.2f}')} s", expand=False)
    for col in ("", "estimate", "truth", "error"):
        table.add_column(col, justify="right")
    m, mt = ad.get("mass_est_kg"), tr.get("mass_kg")
    err = f"{100 * (m - mt) / mt:+.2f} %" if isinstance(m, float) and isinstance(mt, float) else "-"
    table.add_row("m_hat (kg)", _row_fmt(m), _row_fmt(mt), err)
    for a in "pqr":
        table.add_row(f"w1_hat_{a}", _row_fmt(ad.get(f"w1_hat_{a}")), _row_fmt(tr.get(f"w1_{a}")), "")
    for a in "pqr":
        table.add_row(f"w2_hat_{a} (rad/s^2)", _row_fmt(ad.get(f"w2_hat_{a}_radps2")),
                      _row_fmt(tr.get(f"w2_{a}_radps2")), "")
    for a in "pqr":
        bound = " [bound]" if ad.get(f"w3_at_bound_{a}") else ""
        table.add_row(f"w3_hat_{a} = I (kg m^2)", _row_fmt(ad.get(f"w3_hat_{a}_kgm2")) + bound,
                      _row_fmt(tr.get(f"inertia_{a}_kgm2")), "")
    for a in "xyz":
        table.add_row(f"position error {a} (m)", "", "", _row_fmt(tk.get(f"pos_err_{a}_zup_m")))
    for a in "pqr":
        table.add_row(f"rate error {a} (rad/s)", "", "", _row_fmt(tk.get(f"rate_err_{a}_flu_radps")))
    table.add_row("thrust u (N)", _row_fmt(ct.get("thrust_n"), "{:.3f}"), "", "")
    return table


def watch(opts, *, sysid: str = "*", duration_s: float | None = None, plain: bool = False) -> int:
    """A live view, per vehicle (sysid), of m_hat against that vehicle's true mass, w_hat
    against its truth, the errors and its liveliness. ``plain`` prints one line per vehicle
    per second instead of a live table."""
    latest: dict[int | None, dict[str, dict]] = {}
    alive: dict[int | None, bool] = {}
    stop = _stopper(duration_s)
    feed = Feed(opts, sysid)
    try:
        if plain:
            next_print = time.monotonic()
            while not stop():
                item = feed.get(0.05)
                if item is not None:
                    _take(item, latest, alive)
                if time.monotonic() >= next_print:
                    next_print += 1.0
                    for line in _plain_lines(latest, alive):
                        print(line, flush=True)
            return 0
        from rich.live import Live

        with Live(_watch_tables(latest, alive), refresh_per_second=10, transient=False) as live:
            while not stop():
                item = feed.get(0.1)
                while item is not None:
                    _take(item, latest, alive)
                    item = feed.get(0.0)
                live.update(_watch_tables(latest, alive))
        return 0
    finally:
        feed.close()


def _plain_lines(latest: dict, alive: dict) -> list[str]:
    if not latest:
        return ["watch: waiting for a vehicle"]
    out = []
    for s in sorted(latest, key=lambda v: (v is None, v)):
        ad, tr = latest[s].get("adaptation", {}), latest[s].get("truth", {})
        a = alive.get(s)
        out.append(f"watch: vehicle {s if s is not None else '?'} fcu {'alive' if a else 'gone' if a is False else 'waiting'} "
                   f"t={_row_fmt(ad.get('t_s'), '{:.2f}')} s m_hat={_row_fmt(ad.get('mass_est_kg'), '{:.4f}')} kg "
                   f"mass={_row_fmt(tr.get('mass_kg'), '{:.4f}')} kg")
    return out


def _take(item, latest: dict, alive: dict) -> None:
    """One sample into ``latest[sysid][kind]`` (or a liveliness change into ``alive``)."""
    key, payload = item
    s = sysid_of(key)
    if _ALIVE in payload:
        alive[s] = payload[_ALIVE]
        latest.setdefault(s, {})
        return
    latest.setdefault(s, {})[kind_of(key)] = payload


# --- plot --------------------------------------------------------------------------------
def load_jsonl(path: Path, sysid: int | None = None) -> dict[str, dict[str, list]]:
    """JSONL record -> {kind: {field: [values]}} of one vehicle: ``sysid``, or the first one
    in the file (a record of `up --vehicles K` holds them all); bad lines are skipped and
    counted."""
    out: dict[str, dict[str, list]] = {}
    bad = 0
    with path.open() as fh:
        for line in fh:
            try:
                rec = json.loads(line)
                key = rec.pop("key")
                kind = kind_of(key)
            except (ValueError, KeyError, AttributeError, TypeError):
                bad += 1
                continue
            s = sysid_of(key)
            if sysid is None:
                sysid = s
            if s != sysid:
                continue
            cols = out.setdefault(kind, {})
            for k, v in rec.items():
                cols.setdefault(k, []).append(v)
    if bad:
        print(f"plot: skipped {bad} unreadable lines in {path}", file=sys.stderr)
    return out


def plot(path: Path, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = load_jsonl(path)
    ad, tr, tk = data.get("adaptation", {}), data.get("truth", {}), data.get("tracking", {})
    if not ad:
        raise ValueError(f"{path} holds no adaptation samples")
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(9, 3), constrained_layout=True)
    ax.plot(ad["t_s"], ad["mass_est_kg"], label="m_hat")
    if tr:
        ax.plot(tr["t_s"], tr["mass_kg"], "k", lw=1.5, label="true mass")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("kg")
    ax.grid(alpha=0.3)
    ax.legend()
    paths.append(out_dir / "mass.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    for est, truth, name in (("w1_hat_{}", "w1_{}", "w1"), ("w2_hat_{}_radps2", "w2_{}_radps2", "w2"),
                             ("w3_hat_{}_kgm2", "inertia_{}_kgm2", "w3")):
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
        for axi, a in zip(axes, "pqr", strict=True):
            axi.plot(ad["t_s"], ad[est.format(a)], label=est.format(a))
            if tr:
                axi.plot(tr["t_s"], tr[truth.format(a)], "k", lw=1.2, label="truth")
            axi.grid(alpha=0.3)
            axi.legend(fontsize=7)
        axes[-1].set_xlabel("t (s)")
        paths.append(out_dir / f"{name}_hat.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    if tk:
        fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True, constrained_layout=True)
        for a in "xyz":
            axes[0].plot(tk["t_s"], tk[f"pos_err_{a}_zup_m"], label=f"e_{a} (m)")
        for a in "pqr":
            axes[1].plot(tk["t_s"], tk[f"rate_err_{a}_flu_radps"], label=f"e_{a} (rad/s)")
        for axi in axes:
            axi.grid(alpha=0.3)
            axi.legend(fontsize=7)
        axes[-1].set_xlabel("t (s)")
        paths.append(out_dir / "errors.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


# --- the commands ------------------------------------------------------------------------
def cmd_watch(args) -> int:
    """`quadsitl watch`."""
    from gcs_tools.cli_options import zenoh_options

    return watch(zenoh_options(args), sysid=str(args.sysid) if args.sysid else "*",
                 duration_s=args.duration, plain=args.plain or not sys.stdout.isatty())


def cmd_record(args) -> int:
    """`quadsitl record`: a one-line error (exit 2) if --out cannot be written."""
    from fcu.config import ConfigError
    from gcs_tools.cli_options import zenoh_options

    try:
        r = record(zenoh_options(args), Path(args.out), sysid=str(args.sysid) if args.sysid else "*",
                   duration_s=args.duration, until_gone=args.until_gone, until_sim_s=args.until_sim)
    except OSError as exc:
        raise ConfigError(f"record: cannot write --out {args.out}: {exc.strerror or exc}") from None
    total = sum(r["samples"].values())
    print(f"record: {total} samples to {args.out} ({', '.join(f'{k}: {n}' for k, n in sorted(r['samples'].items())) or 'none'}), "
          f"{r['dropped']} dropped")
    return 0


def cmd_plot(args) -> int:
    """`quadsitl plot`."""
    from fcu.config import ConfigError

    try:
        paths = plot(Path(args.file), Path(args.out or Path(args.file).with_suffix("")))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"plot: {exc}") from None
    print("plot: wrote " + ", ".join(str(p) for p in paths))
    return 0
