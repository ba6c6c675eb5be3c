"""The bench's plots (PNG): force tracking per object, mass adaptation, shaking."""

from __future__ import annotations

from pathlib import Path

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.evaluation.tables import display_name
from tacdexgrasp.runtime.metrics import EpisodeResult


def force_tracking_title(name: str, res: EpisodeResult) -> str:
    """A force-tracking panel's title: the object, the method that ran it, the outcome."""
    return f"{display_name(name)} with {res.method} ({'ok' if res.success else 'fail'})"


def plot_results(
    out: Path, force_runs: dict[str, EpisodeResult], mass_run, shake_run
) -> list[Path]:
    """Force tracking, mass adaptation and shaking plots as PNG files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, len(force_runs), figsize=(4 * len(force_runs), 3.2), squeeze=False)
    for ax, (name, res) in zip(axes[0], force_runs.items(), strict=True):
        tr = res.traces
        t = tr["time"] - tr["time"][0]
        for k, finger in enumerate(tr["fingers"]):
            line = ax.plot(t, tr["target_normal"][:, k], "--", lw=1, label=f"{finger} target")
            color = line[0].get_color()
            ax.plot(t, tr["measured_normal"][:, k], "-", lw=1, color=color,
                    label=f"{finger} measured")
        ax.set_title(force_tracking_title(name, res), fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normal force [N]")
    axes[0][0].legend(fontsize=6, ncol=2)
    methods = sorted({res.method for res in force_runs.values()})
    fig.suptitle(
        f"Normal force tracking with {', '.join(methods)}: target (dashed) vs measured",
        fontsize=10,
    )
    fig.tight_layout()
    paths.append(out / "force_tracking.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    robustness = (
        (mass_run, "Mass adaptation (cup, two 30 g steps)", "mass_adaptation.png"),
        (shake_run, "Rapid shaking (bottle)", "shaking.png"),
    )
    for res, title, fname in robustness:
        if res is None:
            continue
        tr = res.traces
        t = tr["time"] - tr["time"][0]
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        a1.plot(t, tr["mass_est"] * GRAVITY, label="G~ estimate")
        a1.plot(t, tr["mass_true"] * GRAVITY, "k--", label="true weight")
        a1.set_ylabel("weight [N]")
        a1.legend(fontsize=8)
        a1.set_title(title)
        for k, finger in enumerate(tr["fingers"]):
            a2.plot(t, tr["target_normal"][:, k], lw=1, label=f"{finger} target")
        a2.set_ylabel("target normal force [N]")
        a2.set_xlabel("time [s]")
        ax3 = a2.twinx()
        ax3.plot(t, tr["wrist_z"], color="0.6", lw=0.8)
        ax3.set_ylabel("wrist z [m]", color="0.5")
        a2.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        paths.append(out / fname)
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths
