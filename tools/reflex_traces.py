"""Traces of the improved method's load reflex (one push), its friction press and its friction
probe, for docs/reflex.md: `python3 tools/reflex_traces.py [--out docs]` writes
reflex_push.png, reflex_press.png and reflex_probe.png (matplotlib) and prints the figures the
doc quotes.

Reads the controller's internal state (the estimator block) and, for the plots only, the
simulation's truth (true mass and friction, the object's pose in the hand).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode import Episode, EpisodeConfig


def trace(obj: str, scenario: str, seed: int = 0, **changes) -> tuple[dict, object]:
    """Run one episode of the default method; per-tick arrays of the transport stage."""
    params = ControllerParams().with_changes(**changes)
    ep = Episode(EpisodeConfig(object=obj, method="robust", scenario=scenario, seed=seed,
                               params=params))
    rows: dict[str, list] = {k: [] for k in (
        "t", "net", "load", "g_est", "g_true", "fn", "slip_mm", "mu_est", "mu_plan",
        "ratio", "mu_true", "event", "slips", "wrist_z", "object_z")}
    start: list = []

    def on(rec) -> None:
        if rec.stage != "transport":
            return
        est = ep.method.estimator
        R, p = rec.wrist_rotation, rec.wrist_position
        in_hand = R.T @ (rec.object_position - p)
        if not start:
            start.append(in_hand)
        fn = [float(rec.measured_forces[k] @ rec.normals[k]) if rec.in_contact[k] else 0.0
              for k in range(4)]
        ratio = rec.force_ratio * rec.mu_est
        rows["t"].append(rec.time)
        rows["net"].append(rec.measured_forces.sum(axis=0))
        rows["load"].append(est.load.load.copy() if est.load.active else np.zeros(3))
        rows["g_est"].append(rec.mass_est * GRAVITY)
        rows["g_true"].append(rec.mass_true * GRAVITY)
        rows["fn"].append(sum(fn))
        rows["slip_mm"].append(1000 * float(np.linalg.norm(in_hand - start[0])))
        rows["mu_est"].append(rec.mu_est)
        rows["mu_plan"].append(est.probe.mu_plan)
        rows["ratio"].append(float(np.nanmax(ratio)) if np.isfinite(ratio).any() else np.nan)
        rows["mu_true"].append(rec.mu_true)
        rows["event"].append(any(e.startswith("push") for e in rec.events))
        rows["slips"].append(bool(rec.slipping.any()))
        rows["wrist_z"].append(rec.wrist_position[2])
        rows["object_z"].append(rec.object_position[2])

    result = ep.run(on_tick=on)
    return {k: np.array(v) for k, v in rows.items()}, result


def plot_push(out: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    # without the press (the default), as tests/test_slip_reflex.py's push: with it this one
    # episode turns the box 16.6 deg in the push (docs/reflex.md)
    for label, changes, style in (("reflex on", {"friction_press": 0.0}, "-"),
                                  ("load estimate off", {"external_load": False,
                                                         "friction_press": 0.0}, "--")):
        tr, res = trace("white_box", "disturb-z", **changes)
        t0 = tr["t"][np.argmax(tr["event"])]
        t = tr["t"] - t0
        print(f"push, {label}: held (public) {res.success_public}, "
              f"{res.failure_reason_public or 'kept'}, G~/G {res.g_est_over_g:.2f}, "
              f"F_max/G {res.f_max_over_g:.2f}")
        axes[0].plot(t, tr["net"][:, 2], style, label=f"net contact force z ({label})")
        if label == "reflex on":
            axes[0].plot(t, tr["load"][:, 2], style, label="external load estimate z")
            axes[0].plot(t, tr["g_true"], ":", color="k", label="true weight")
        axes[1].plot(t, tr["g_est"], style, label=f"G~ ({label})")
        axes[1].plot(t, tr["fn"], style, label=f"summed normal force ({label})")
        axes[2].plot(t, tr["slip_mm"], style, label=f"object motion in the hand ({label})")
    axes[0].set_ylabel("[N]")
    axes[1].set_ylabel("[N]")
    axes[2].set_ylabel("[mm]")
    axes[2].set_xlabel("time since the push began [s] (white box, push down 1 x weight, 2 s)")
    for ax in axes:
        ax.axvspan(0.0, 2.0, color="0.9")
        ax.legend(fontsize=7)
    axes[2].set_ylim(0, 30)
    fig.tight_layout()
    fig.savefig(out / "reflex_push.png", dpi=90)


def plot_press(out: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    press = {"friction_press": 0.0015, "inertia_window": 15}  # as measured (off by default)
    for label, changes, style in (("press", press, "-"), ("no press", {}, "--")):
        tr, res = trace("bottle", "lift_hold", **changes)
        t = tr["t"] - tr["t"][0]
        print(f"press, {label}: mu~/mu {res.mu_est_over_mu:.2f} (true mu {res.friction:.2f}), "
              f"held {res.success}, F_max/G {res.f_max_over_g:.2f}, F_max/floor "
              f"{res.f_max_over_floor:.2f}")
        if label == "press":
            axes[0].plot(t, tr["mu_true"], ":", color="k", label="true mu (analysis only)")
            axes[0].plot(t, tr["ratio"], style, label="largest measured |f_t| / f_n (press)")
        axes[0].plot(t, tr["mu_est"], style, label=f"mu~ ({label})")
        axes[1].plot(t, 1000 * (tr["wrist_z"] - tr["wrist_z"][0]), style,
                     label=f"wrist height from the grasp [mm] ({label})")
        axes[1].plot(t, 1000 * (tr["object_z"] - tr["object_z"][0]), style,
                     label=f"object height from the table [mm] ({label})")
    axes[1].set_xlabel("time since the transport began [s] (bottle, lift and hold)")
    axes[0].set_xlim(0.0, 4.0)
    axes[1].set_ylim(-3.0, 12.0)
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "reflex_press.png", dpi=90)


def plot_probe(out: Path) -> None:
    import matplotlib.pyplot as plt

    tr, res = trace("soft_toy", "lift_hold", friction_probe=True, friction_press=0.0)
    print(f"probe: mu~/mu {res.mu_est_over_mu:.2f} (true mu {res.friction:.2f}), held "
          f"{res.success_public}, F_max/G {res.f_max_over_g:.2f}")
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    t = tr["t"]
    axes[0].plot(t, tr["mu_true"], ":", color="k", label="true mu (analysis only)")
    axes[0].plot(t, tr["mu_est"], label="mu~ (the estimate)")
    axes[0].plot(t, tr["mu_plan"], label="mu planned by the probe")
    axes[0].plot(t, tr["ratio"], label="largest measured |f_t| / f_n")
    slips = tr["slips"]
    axes[0].plot(t[slips], tr["ratio"][slips], "rx", label="slip seen in the taxel field")
    axes[1].plot(t, tr["fn"], label="summed normal force [N]")
    axes[1].plot(t, tr["slip_mm"], label="object motion in the hand [mm]")
    axes[1].set_xlabel("time [s] (soft toy, lift and hold)")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "reflex_probe.png", dpi=90)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs", help="folder for the PNG files")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_push(out)
    plot_press(out)
    plot_probe(out)


if __name__ == "__main__":
    main()
