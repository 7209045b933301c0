"""Figures laid out like the paper's (matplotlib, rendered off-screen)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError(
            "plots need matplotlib, a dependency of uotcs-lab: reinstall it "
            "(pip install uotcs-lab) or pip install matplotlib"
        ) from exc
    return plt


_AXES = {"elevation": (1, "elevation [deg]"), "pitch": (2, "pitch [deg]")}


def plot_scenario(scenario, results, path: str | Path) -> Path:
    """One panel per measured axis, every curve with its paper label and line style."""
    plt = _pyplot()
    axes_names = scenario.measure
    fig, axes = plt.subplots(len(axes_names), 1, figsize=(7.5, 3.2 * len(axes_names)), squeeze=False)
    for ax, name in zip(axes[:, 0], axes_names):
        idx, ylabel = _AXES[name]
        for label, res in results.items():
            tr = res.trajectory
            ax.plot(tr.t, np.degrees(tr.x[:, idx]), res.curve.style, lw=1.4, label=f"({label}) {res.curve.description}")
        ref = next(iter(results.values())).trajectory.ref[:, idx]
        ax.plot(tr.t, np.degrees(ref), "k--", lw=0.8, label="setpoint")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{scenario.name}: {scenario.title}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
