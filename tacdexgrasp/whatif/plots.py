"""The what-if's figures and per-tick table, written to a folder (matplotlib, no display).

- `normal_targets.png`: per finger, the target normal force f . n [N], recorded vs what-if;
- `estimates.png`: mu~ and |G~| [N], recorded vs what-if;
- `summed_force.png`: sum_i |f_i| [N] of the recorded and what-if targets, the measured
  forces and the object's weight;
- `cone_margin.png`: per finger, mu f_n - |f_t| [N] of each target in the recorded contact's
  cone, with the ticks where the what-if target leaves it marked;
- `whatif.csv`: those series per tick; `summary.json`: the comparison.
Ticks where the blocks did not step are left blank (NaN).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tacdexgrasp.core import strict_json
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.whatif.comparison import Comparison, cone_margin, summed_force
from tacdexgrasp.whatif.replay import ReplayTrace
from tacdexgrasp.whatif.stream import ObservationStream

RECORDED_STYLE = {"color": "0.35", "lw": 1.2, "label": "recorded"}
WHATIF_STYLE = {"color": "tab:blue", "lw": 1.2, "label": "what-if"}


def series(stream: ObservationStream, whatif: ReplayTrace) -> dict[str, np.ndarray]:
    """Every plotted series by column name (n,) each, NaN where the blocks did not step."""
    blank = ~stream.stepped
    out: dict[str, np.ndarray] = {"tick": stream.ticks, "time_s": stream.times}
    rec_margin = cone_margin(stream, stream.targets, stream.has_target)
    wi_margin = cone_margin(stream, whatif.targets, whatif.has_target)
    for i, f in enumerate(FINGERS):
        n = stream.normals[:, i]
        rec = np.where(stream.has_target[:, i], np.einsum("kj,kj->k", stream.targets[:, i], n), 0)
        wi = np.where(whatif.has_target[:, i], np.einsum("kj,kj->k", whatif.targets[:, i], n), 0)
        out[f"{f}_normal_recorded_n"] = rec
        out[f"{f}_normal_whatif_n"] = wi
        out[f"{f}_margin_recorded_n"] = rec_margin[:, i]
        out[f"{f}_margin_whatif_n"] = wi_margin[:, i]
    out["mu_recorded"] = stream.mu_est
    out["mu_whatif"] = whatif.mu
    out["support_recorded_n"] = np.linalg.norm(stream.gravity_est, axis=1)
    out["support_whatif_n"] = np.linalg.norm(whatif.gravity, axis=1)
    out["summed_recorded_n"] = summed_force(stream.targets)
    out["summed_whatif_n"] = summed_force(whatif.targets)
    out["summed_measured_n"] = summed_force(stream.measured)
    for key, values in out.items():
        if key not in ("tick", "time_s"):
            out[key] = np.where(blank, np.nan, values)
    return out


def write_csv(columns: dict[str, np.ndarray], path: Path) -> Path:
    """One row per tick, a header of the column names."""
    names = list(columns)
    table = np.column_stack([np.asarray(columns[k], float) for k in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    return path


def write_plots(
    stream: ObservationStream, whatif: ReplayTrace, comparison: Comparison, out_dir
) -> list[Path]:
    """Write the figures, the CSV and the summary into `out_dir` (made if needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = series(stream, whatif)
    t = cols["time_s"]
    title = f"{comparison.recording}: {comparison.method_recorded} recorded vs what-if"
    written = []

    def save(fig, name: str) -> None:
        rows = fig.axes[0].get_gridspec().nrows
        bottom, top = (0.09, 0.9) if rows > 1 else (0.16, 0.82)
        fig.suptitle(title, fontsize=9)
        fig.subplots_adjust(left=0.07, right=0.98, bottom=bottom, top=top, hspace=0.3, wspace=0.2)
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for ax, f in zip(axes.flat, FINGERS, strict=True):
        ax.plot(t, cols[f"{f}_normal_recorded_n"], **RECORDED_STYLE)
        ax.plot(t, cols[f"{f}_normal_whatif_n"], **WHATIF_STYLE)
        ax.set_title(f"{f}: target normal force [N]", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("sim time [s]")
    save(fig, "normal_targets.png")

    fig, (ax_mu, ax_g) = plt.subplots(1, 2, figsize=(10, 3.5), sharex=True)
    ax_mu.plot(t, cols["mu_recorded"], **RECORDED_STYLE)
    ax_mu.plot(t, cols["mu_whatif"], **WHATIF_STYLE)
    ax_mu.set_title("mu~", fontsize=9)
    ax_g.plot(t, cols["support_recorded_n"], **RECORDED_STYLE)
    ax_g.plot(t, cols["support_whatif_n"], **WHATIF_STYLE)
    ax_g.set_title("|G~| [N]", fontsize=9)
    for ax in (ax_mu, ax_g):
        ax.set_xlabel("sim time [s]")
    ax_mu.legend(fontsize=8)
    save(fig, "estimates.png")

    fig, ax = plt.subplots(figsize=(10, 3.5))
    ax.plot(t, cols["summed_recorded_n"], **RECORDED_STYLE)
    ax.plot(t, cols["summed_whatif_n"], **WHATIF_STYLE)
    ax.plot(t, cols["summed_measured_n"], color="tab:pink", lw=0.8, label="measured")
    if np.isfinite(comparison.weight_n):
        ax.axhline(comparison.weight_n, color="k", ls=":", lw=0.8, label="weight")
    ax.set_title("summed force sum |f_i| [N]", fontsize=9)
    ax.set_xlabel("sim time [s]")
    ax.legend(fontsize=8)
    save(fig, "summed_force.png")

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for ax, f in zip(axes.flat, FINGERS, strict=True):
        wi = cols[f"{f}_margin_whatif_n"]
        ax.plot(t, cols[f"{f}_margin_recorded_n"], **RECORDED_STYLE)
        ax.plot(t, wi, **WHATIF_STYLE)
        outside = np.nan_to_num(wi, nan=0.0) < 0
        ax.plot(t[outside], wi[outside], "x", color="tab:red", ms=4, label="what-if outside")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"{f}: cone margin mu f_n - |f_t| [N] (mu {comparison.cone_mu})", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("sim time [s]")
    save(fig, "cone_margin.png")

    written.append(write_csv(cols, out / "whatif.csv"))
    summary = out / "summary.json"
    summary.write_text(strict_json.dumps(comparison.to_dict(), indent=2) + "\n")
    written.append(summary)
    return written
