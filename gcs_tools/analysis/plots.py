"""Figures like the paper's Figures 2-11, from run results (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

from fcu.config import Controller

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STYLE = {"nested-adaptive-lyapunov": "-", "nested-adaptive-paper": "--", "clatc": "-.", "asmc": ":", "pd": (0, (5, 1))}


def _grid(rows: int, title: str):
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.4 * rows), sharex=True, constrained_layout=True)
    fig.suptitle(title)
    return fig, list(axes) if rows > 1 else [axes]


def _save(fig, out: Path, name: str) -> Path:
    path = out / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _traces(results, out: Path, name: str, title: str, series: list[tuple[str, str, str | None]]):
    """One panel per (column, label, desired column or None), every run overlaid."""
    fig, axes = _grid(len(series), title)
    for ax, (col, label, desired) in zip(axes, series, strict=True):
        if desired is not None and results:
            c0 = results[0].cols
            ax.plot(c0["t_s"], c0[desired], color="k", lw=1.0, alpha=0.6, label="desired")
        for r in results:
            ax.plot(r.cols["t_s"], r.cols[col], ls=STYLE.get(r.name, "-"), lw=1.0, label=r.name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, out, name)


def paper_figures(results, scenario, out: Path) -> list[Path]:
    ok = [r for r in results if r.diverged_at_s is None]
    paths = [
        _traces(ok, out, "fig02_rates.png", "Body rates (zup/FLU)", [
            ("p_radps", "p (rad/s)", "p_radps_d"), ("q_radps", "q (rad/s)", "q_radps_d"),
            ("r_radps", "r (rad/s)", "r_radps_d")]),
        _traces(ok, out, "fig03_angles.png", "Euler angles (zup)", [
            ("phi_rad", "phi (rad)", "phi_rad_d"), ("theta_rad", "theta (rad)", "theta_rad_d"),
            ("psi_rad", "psi (rad)", "psi_rad_d")]),
        _traces(ok, out, "fig04_positions.png", "Position (zup)", [
            ("x_m", "x (m)", "x_m_d"), ("y_m", "y (m)", "y_m_d"), ("z_m", "z (m)", "z_m_d")]),
        _traces(ok, out, "fig05_inputs.png", "Control inputs", [
            ("u_n", "u (N)", None), ("tau_p_nm", "tau_p (N m)", None),
            ("tau_q_nm", "tau_q (N m)", None), ("tau_r_nm", "tau_r (N m)", None)]),
    ]
    # Tracking errors (Figure 6).
    fig, axes = _grid(6, "Tracking errors")
    for ax, (col, label) in zip(axes, [("x_m", "x"), ("y_m", "y"), ("z_m", "z"),
                                       ("phi_rad", "phi"), ("theta_rad", "theta"), ("psi_rad", "psi")],
                                strict=True):
        for r in ok:
            ax.plot(r.cols["t_s"], r.cols[col] - r.cols[col + "_d"], ls=STYLE.get(r.name, "-"), lw=1.0, label=r.name)
        ax.set_ylabel(f"e_{label}")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t (s)")
    paths.append(_save(fig, out, "fig06_errors.png"))
    # 3-D path (Figure 7).
    fig = plt.figure(figsize=(7, 6), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    if ok:
        c0 = ok[0].cols
        ax.plot(c0["x_m_d"], c0["y_m_d"], c0["z_m_d"], "k", lw=1.0, alpha=0.6, label="desired")
    for r in ok:
        ax.plot(r.cols["x_m"], r.cols["y_m"], r.cols["z_m"], ls=STYLE.get(r.name, "-"), lw=1.0, label=r.name)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out, "fig07_path3d.png"))
    # m_hat against the true mass (Figure 8).
    fig, axes = _grid(1, "Mass estimate")
    if ok:
        axes[0].plot(ok[0].cols["t_s"], ok[0].cols["mass_true_kg"], "k", lw=1.5, label="true mass")
    for r in ok:
        axes[0].plot(r.cols["t_s"], r.cols["mass_est_kg"], ls=STYLE.get(r.name, "-"), lw=1.0, label=r.name)
    axes[0].set_ylabel("m (kg)")
    axes[0].set_xlabel("t (s)")
    axes[0].grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    paths.append(_save(fig, out, "fig08_mass.png"))
    # w1_hat, w2_hat, w3_hat against truth (Figures 9-11), adaptive runs only.
    adaptive = [r for r in ok if r.config.controller in (Controller.NESTED_ADAPTIVE, Controller.CLATC)]
    for k, (prefix, truth, label) in enumerate([
        ("w1_hat", "w1_true", "w1_hat"), ("w2_hat", "w2_true", "w2_hat (rad/s^2)"),
        ("w3_hat", "inertia_true", "w3_hat = I (kg m^2)")]):
        fig, axes = _grid(3, f"{label} against truth")
        for ax, a in zip(axes, "pqr", strict=True):
            if adaptive:
                ax.plot(adaptive[0].cols["t_s"], adaptive[0].cols[f"{truth}_{a}"], "k", lw=1.5, label="true")
            for r in adaptive:
                ax.plot(r.cols["t_s"], r.cols[f"{prefix}_{a}"], ls=STYLE.get(r.name, "-"), lw=1.0, label=r.name)
            ax.set_ylabel(f"{prefix}_{a}")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7, ncol=3)
        axes[-1].set_xlabel("t (s)")
        paths.append(_save(fig, out, f"fig{9 + k:02d}_{prefix}.png"))
    return paths
