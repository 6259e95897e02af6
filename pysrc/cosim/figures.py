"""Figures like the papers' (matplotlib, PNG, no display needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402


def tracking_figure(path: Path, time: np.ndarray, reference: np.ndarray, output: np.ndarray,
                    title: str, unit: str = "m", window: float | None = None) -> None:
    """Reference and output over time (top) and the tracking error (bottom), like Figs. 4-6 of 000."""
    keep = slice(None) if window is None else time <= window
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    top.plot(time[keep], reference[keep], "k--", lw=1.0, label="reference r")
    top.plot(time[keep], output[keep], "b", lw=1.0, label="output y")
    top.set_ylabel(f"position [{unit}]")
    # the legend sits above the axes: inside, it covered the last period's peak
    top.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8, frameon=False)
    fig.suptitle(title)
    bottom.plot(time[keep], (reference - output)[keep], "r", lw=0.8)
    bottom.set_ylabel(f"error r - y [{unit}]")
    bottom.set_xlabel("time [s]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def per_period_figure(path: Path, series: dict[str, np.ndarray], title: str, unit: str = "m") -> None:
    """RMS tracking error per period for several runs (legend: the keys of ``series``), on a
    log scale."""
    fig, axis = plt.subplots(figsize=(8, 4.5))
    for label, rms in series.items():
        axis.semilogy(np.arange(1, len(rms) + 1), rms, "o-", label=label)
    axis.set_xlabel("period (2 s each)")
    axis.set_ylabel(f"RMS error r - x1 [{unit}]")
    axis.set_xticks(np.arange(1, max(len(rms) for rms in series.values()) + 1))
    axis.set_title(title)
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def magnitude_figure(path: Path, omega: np.ndarray, curves: dict[str, np.ndarray],
                     limit: float | None = 1.0, title: str = "") -> None:
    """Magnitudes over frequency (rad/s), e.g. the regeneration spectrum against its bound 1."""
    fig, axis = plt.subplots(figsize=(7, 4))
    for label, magnitude in curves.items():
        axis.semilogx(omega, magnitude, label=label)
    if limit is not None:
        axis.axhline(limit, color="k", ls="--", lw=0.8, label=f"bound {limit:g}")
    axis.set_xlabel("frequency [rad/s]")
    axis.set_ylabel("magnitude")
    axis.set_title(title)
    axis.grid(True, which="both", alpha=0.3)
    axis.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
