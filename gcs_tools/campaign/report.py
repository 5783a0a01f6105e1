"""A campaign's summary and figures, from its stored rows (every sample once).

* per controller: runs, successes, diverged/errors, failed (flew to the end but did not hold
  its reference), m_hat settled within 2 % after every payload event, fitness (median, 5th percentile), the
  grab's m_hat settling (median, 95th percentile, unsettled count) and z dip (median, worst);
* the worst runs: failures first (error, diverged, unsettled), then the lowest fitness;
* figures: success rate over the first two grid parameters (payload_fraction x motor_tau_s
  in the shipped sweep), one panel per controller; fitness and settling distributions per
  controller.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

WORST = 10


def _vals(rows, key):
    return np.array([r[key] for r in rows if r.get(key) is not None and math.isfinite(r[key])], dtype=float)


def _pct(a: np.ndarray, q: float):
    return float(np.percentile(a, q)) if len(a) else None


def summarise(rows: list[dict], spec) -> dict:
    per = {}
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c]
        fit, settle, dip = _vals(rs, "fitness_avg_pct"), _vals(rs, "grab_settle_s"), _vals(rs, "grab_z_dip_mm")
        per[c] = {
            "runs": len(rs), "success": sum(bool(r["success"]) for r in rs),
            "diverged": sum(r["status"] == "diverged" for r in rs), "errors": sum(r["status"] == "error" for r in rs),
            "failed": sum(r["status"] == "ok" and not r["success"] for r in rs),
            "mhat_settled": sum(bool(r["mhat_settled"]) for r in rs),
            "fitness_median_pct": _pct(fit, 50), "fitness_p5_pct": _pct(fit, 5),
            "grab_settle_median_s": _pct(settle, 50), "grab_settle_p95_s": _pct(settle, 95),
            "grab_z_dip_median_mm": _pct(dip, 50), "grab_z_dip_worst_mm": float(dip.min()) if len(dip) else None,
            "wall_s_median": _pct(_vals(rs, "wall_s"), 50),
        }
    order = {"error": 0, "diverged": 1}

    def badness(r):
        return (order.get(r["status"], 2 if not r["success"] else 3),
                r["fitness_avg_pct"] if r.get("fitness_avg_pct") is not None else -math.inf)

    worst = sorted(rows, key=badness)[:WORST]
    params = [f"p_{a.name}" for a in spec.axes]
    return {"name": spec.name, "n_samples": spec.n_samples, "n_rows": len(rows), "controllers": per,
            "worst": [{k: r.get(k) for k in ("sample", "controller", "status", "reason", "error",
                                              "fitness_avg_pct", "grab_settle_s", "grab_z_dip_mm", *params)}
                      for r in worst]}


def format_summary(summary: dict, spec) -> str:
    lines = [f"campaign {summary['name']}: {summary['n_rows']} of {summary['n_samples']} samples"]
    head = (f"{'controller':<10} {'runs':>5} {'success':>8} {'diverged':>8} {'errors':>6} {'failed':>6} {'m̂ ±2 %':>7} "
            f"{'fitness med/p5 %':>17} {'settle med/p95 s':>17} {'z dip med/worst mm':>19}")
    lines.append(head)

    def f(v, fmt):
        return "–" if v is None else format(v, fmt)

    for c, s in summary["controllers"].items():
        rate = f"{100 * s['success'] / s['runs']:.0f} %" if s["runs"] else "–"
        settled = f"{100 * s['mhat_settled'] / s['runs']:.0f} %" if s["runs"] else "–"
        lines.append(f"{c:<10} {s['runs']:>5} {rate:>8} {s['diverged']:>8} {s['errors']:>6} {s['failed']:>6} {settled:>7} "
                     f"{f(s['fitness_median_pct'], '.2f') + ' / ' + f(s['fitness_p5_pct'], '.2f'):>17} "
                     f"{f(s['grab_settle_median_s'], '.2f') + ' / ' + f(s['grab_settle_p95_s'], '.2f'):>17} "
                     f"{f(s['grab_z_dip_median_mm'], '.1f') + ' / ' + f(s['grab_z_dip_worst_mm'], '.1f'):>19}")
    lines.append(f"worst {len(summary['worst'])} runs (replay one: quadsitl campaign replay DIR --sample K):")
    for w in summary["worst"]:
        params = ", ".join(f"{k[2:]}={v:.3g}" if isinstance(v, float) else f"{k[2:]}={v}"
                           for k, v in w.items() if k.startswith("p_"))
        state = w["status"] if w["status"] != "ok" else ("ok" if w.get("reason") is None else "failed")
        why = w.get("error") or w.get("reason") or ""
        lines.append(f"  #{w['sample']:<5} {w['controller']:<6} {state:<9} fitness {f(w['fitness_avg_pct'], '.2f'):>7} "
                     f"settle {f(w['grab_settle_s'], '.2f'):>5} s  {params}  {why}")
    return "\n".join(lines)


def write_summary(out: Path, summary: dict) -> Path:
    p = Path(out) / "summary.json"
    p.write_text(json.dumps(summary, indent=2, default=str))
    return p


def plot_campaign(rows: list[dict], spec, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    grid = [a for a in spec.axes if a.is_grid]
    if len(grid) >= 2:
        ax_y, ax_x = grid[0], grid[1]
        fig, axes = plt.subplots(1, len(spec.controllers), figsize=(4.2 * len(spec.controllers), 3.6),
                                 squeeze=False, constrained_layout=True)
        for ax, c in zip(axes[0], spec.controllers, strict=True):
            rate = np.full((len(ax_y.args), len(ax_x.args)), np.nan)
            for i, vy in enumerate(ax_y.args):
                for j, vx in enumerate(ax_x.args):
                    cell = [r for r in rows if r["controller"] == c and r[f"p_{ax_y.name}"] == vy
                            and r[f"p_{ax_x.name}"] == vx]
                    if cell:
                        rate[i, j] = 100.0 * sum(bool(r["success"]) for r in cell) / len(cell)
            im = ax.imshow(rate, origin="lower", vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
            ax.set_xticks(range(len(ax_x.args)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ax_x.args])
            ax.set_yticks(range(len(ax_y.args)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ax_y.args])
            ax.set_xlabel(ax_x.name)
            ax.set_ylabel(ax_y.name)
            ax.set_title(f"{c}: success %")
            for i in range(rate.shape[0]):
                for j in range(rate.shape[1]):
                    if np.isfinite(rate[i, j]):
                        ax.text(j, i, f"{rate[i, j]:.0f}", ha="center", va="center", fontsize=8)
        fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
        p = out / "success_rate.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    edges = {k: np.histogram_bin_edges(v, bins=30) if len(v) else None
             for k in ("fitness_avg_pct", "grab_settle_s") for v in [_vals(rows, k)]}
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c]
        fit = _vals(rs, "fitness_avg_pct")
        settle = _vals(rs, "grab_settle_s")
        if len(fit):
            a1.hist(fit, bins=edges["fitness_avg_pct"], alpha=0.6, label=f"{c} ({len(fit)})")
        if len(settle):
            a2.hist(settle, bins=edges["grab_settle_s"], alpha=0.6, label=f"{c} ({len(settle)} settled)")
    a1.set_xlabel("fitness, average of 8 states (%)")
    a1.set_ylabel("runs")
    a2.set_xlabel("m̂ within 2 % after the grab (s)")
    for a in (a1, a2):
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    p = out / "distributions.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    return written
