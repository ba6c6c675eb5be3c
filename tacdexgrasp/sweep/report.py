"""The sweep's report: summary.md, the Pareto plots and the best preset.

One point per configuration (method and parameter set), pooled over objects, scenarios, rigs
and seeds: its success rate (ours, 1 cm / 10 deg; the public one beside it) against its mean
F_max/G (the peak summed contact force over the weight; lower is gentler), over the episodes
that ran (rows with an error count apart and in neither). The Pareto front is the set of
configurations that no other beats on both (at least the success and at most the F_max/G,
better on one).

The best configuration, by the sweep's objective (or `objective`):

- "success": the highest success rate; ties go to the lower F_max/G.
- "f_max": the lowest F_max/G among those with a success rate >= min_success (none: as
  "success", and the summary says so).
- "pareto": the knee of the Pareto front: with both axes scaled to [0, 1] over the front,
  the point farthest above the line joining its two ends (largest success' - F_max/G');
  with two points or fewer, as "success".

Its parameters are written as `best_preset.json`, a preset as the console saves one
(ControllerParams.save, written to a temporary file and renamed): `--params FILE` (run,
bench, whatif) and the console's preset loader (`--presets DIR`, name "best_preset") read it.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tacdexgrasp.sweep.results import PARAM_PREFIX, params_of, read_rows, results_path
from tacdexgrasp.sweep.spec import OBJECTIVES, Objective

BEST_PRESET = "best_preset.json"


@dataclass
class Point:
    """A configuration's (or a configuration's on one object) figures."""

    method: str
    param_set: str
    label: str
    n: int = 0
    errors: int = 0
    success: float = math.nan
    success_public: float = math.nan
    f_max_mean: float = math.nan
    f_max_median: float = math.nan
    f_peak_mean: float = math.nan
    pareto: bool = False
    rows: list = field(default_factory=list, repr=False)

    @property
    def ok(self) -> int:
        return self.n - self.errors

    @property
    def valid(self) -> bool:
        return self.ok > 0 and math.isfinite(self.f_max_mean)


def _nanmean(values) -> float:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(vals)) if vals else math.nan


def _nanmedian(values) -> float:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.median(vals)) if vals else math.nan


def points(rows: list[dict]) -> list[Point]:
    """One Point per (method, param_set), in the order the rows first name them."""
    groups: dict[tuple, Point] = {}
    for r in rows:
        key = (r["method"], r["param_set"])
        if key not in groups:
            groups[key] = Point(r["method"], r["param_set"], r.get("param_label") or "")
        groups[key].rows.append(r)
    for p in groups.values():
        ok = [r for r in p.rows if not r.get("error")]
        p.n, p.errors = len(p.rows), len(p.rows) - len(ok)
        if ok:
            p.success = float(np.mean([bool(r["success"]) for r in ok]))
            p.success_public = float(np.mean([bool(r["success_public"]) for r in ok]))
            p.f_max_mean = _nanmean(r["f_max_over_g"] for r in ok)
            p.f_max_median = _nanmedian(r["f_max_over_g"] for r in ok)
            p.f_peak_mean = _nanmean(r["f_peak_contact_over_g"] for r in ok)
    mark_pareto(list(groups.values()))
    return list(groups.values())


def mark_pareto(pts: list[Point]) -> list[Point]:
    """Set `pareto` on the points no other dominates (success up, F_max/G down)."""
    valid = [p for p in pts if p.valid]
    for p in pts:
        p.pareto = p.valid and not any(
            q.success >= p.success and q.f_max_mean <= p.f_max_mean
            and (q.success > p.success or q.f_max_mean < p.f_max_mean)
            for q in valid
        )
    return [p for p in pts if p.pareto]


def _by_success(pts: list[Point]) -> Point:
    return min(pts, key=lambda p: (-p.success, p.f_max_mean, p.method, p.param_set))


def best(pts: list[Point], objective: Objective) -> tuple[Point | None, str]:
    """The best point by `objective` and a sentence saying how it was chosen."""
    valid = [p for p in pts if p.valid]
    if not valid:
        return None, "no parameter set has an episode that ran"
    if objective.kind == "f_max":
        able = [p for p in valid if p.success >= objective.min_success - 1e-12]
        if able:
            pick = min(able, key=lambda p: (p.f_max_mean, -p.success, p.method, p.param_set))
            return pick, (f"lowest mean F_max/G among the sets with success >= "
                          f"{objective.min_success:.0%}")
        return _by_success(valid), (f"no set reaches success {objective.min_success:.0%}: "
                                    "the highest success rate, ties to the lower F_max/G")
    if objective.kind == "pareto":
        front = sorted((p for p in valid if p.pareto), key=lambda p: (p.f_max_mean, p.success))
        if len(front) > 2:
            f = np.array([p.f_max_mean for p in front])
            s = np.array([p.success for p in front])
            fn = (f - f.min()) / (np.ptp(f) or 1.0)
            sn = (s - s.min()) / (np.ptp(s) or 1.0)
            return front[int(np.argmax(sn - fn))], "the knee of the Pareto front"
        return _by_success(valid), ("the Pareto front has two points or fewer: the highest "
                                    "success rate, ties to the lower F_max/G")
    return _by_success(valid), "the highest success rate, ties to the lower F_max/G"


def save_preset(params, path: Path) -> Path:
    """Write a preset as the console does: ControllerParams.save to a temporary file in the
    same folder, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        params.save(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _varying(rows: list[dict], meta: dict) -> list[str]:
    """Parameter names whose values differ between rows (and those the sweep swept)."""
    names = [k[len(PARAM_PREFIX):] for k in (rows[0] if rows else {})
             if k.startswith(PARAM_PREFIX)]
    out = [n for n in names if len({repr(r.get(PARAM_PREFIX + n)) for r in rows}) > 1]
    for n in meta.get("swept", []):
        if n not in out and n in names:
            out.append(n)
    return out


def _cell(x: float, pct: bool = False) -> str:
    if not math.isfinite(x):
        return "-"
    return f"{x * 100:.0f}%" if pct else f"{x:.2f}"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_") or "object"


def _values(p: Point, names: list[str]) -> str:
    r = p.rows[0]
    parts = []
    for n in names:
        v = r.get(PARAM_PREFIX + n)
        parts.append(f"{n}={v:.4g}" if isinstance(v, float) else f"{n}={v}")
    return ", ".join(parts) or "base"


def _plot(pts: list[Point], best_pt: Point | None, title: str, path: Path,
          names: list[str]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    methods = list(dict.fromkeys(p.method for p in pts))
    for i, m in enumerate(methods):
        mine = [p for p in pts if p.method == m and p.valid]
        ax.scatter([p.f_max_mean for p in mine], [p.success * 100 for p in mine], s=28,
                   color=f"C{i}", alpha=0.75, label=m, zorder=2)
    front = sorted((p for p in pts if p.pareto), key=lambda p: p.f_max_mean)
    if front:
        ax.plot([p.f_max_mean for p in front], [p.success * 100 for p in front], "k-",
                lw=1, zorder=1)
        ax.scatter([p.f_max_mean for p in front], [p.success * 100 for p in front], s=70,
                   facecolors="none", edgecolors="k", label="Pareto front", zorder=3)
    if best_pt is not None and best_pt.valid:
        ax.scatter([best_pt.f_max_mean], [best_pt.success * 100], marker="*", s=220,
                   color="gold", edgecolors="k", label="best", zorder=4)
    if len(pts) <= 24:
        for p in pts:
            if p.valid:
                ax.annotate(_values(p, names), (p.f_max_mean, p.success * 100), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("F_max/G (mean peak summed contact force / weight; lower is gentler)")
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-5, 105)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_report(results, out, objective: Objective | str | None = None) -> dict:
    """Write summary.md, pareto.png, pareto_<object>.png and best_preset.json to `out` from
    a results file (or a sweep's output folder); return what was written and the best."""
    rows, meta = read_rows(results)
    if not rows:
        raise ValueError(f"{results_path(results)}: no episodes in the results file")
    if isinstance(objective, str):
        if objective not in OBJECTIVES:
            raise ValueError(f"objective: unknown kind {objective!r}; valid: "
                             f"{', '.join(OBJECTIVES)}")
        objective = Objective(objective, float(meta.get("objective", {}).get("min_success", 1)))
    if objective is None:
        o = meta.get("objective") or {}
        objective = Objective(o.get("kind", "success"), float(o.get("min_success", 1.0)))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = _varying(rows, meta)
    pts = points(rows)
    best_pt, how = best(pts, objective)
    files = [_plot(pts, best_pt, "All objects: one point per parameter set",
                   out / "pareto.png", names)]
    by_object: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_object[r["object"]].append(r)
    per_object: dict[str, list[Point]] = {}
    for obj, obj_rows in by_object.items():
        per_object[obj] = points(obj_rows)
        match = None
        if best_pt is not None:
            match = next((p for p in per_object[obj] if (p.method, p.param_set)
                          == (best_pt.method, best_pt.param_set)), None)
        files.append(_plot(per_object[obj], match, f"{obj}: one point per parameter set",
                           out / f"pareto_{_slug(obj)}.png", names))
    preset = None
    if best_pt is not None:
        preset = save_preset(params_of(best_pt.rows[0]), out / BEST_PRESET)
        files.append(preset)
    text = _markdown(rows, meta, pts, per_object, best_pt, how, objective, names, files)
    (out / "summary.md").write_text(text)
    files.insert(0, out / "summary.md")
    result = {"files": [str(f) for f in files], "objective": objective.kind,
              "param_sets": len(pts), "episodes": len(rows),
              "errors": sum(p.errors for p in pts), "pareto": sum(p.pareto for p in pts)}
    if best_pt is not None:
        result["best"] = {"method": best_pt.method, "param_set": best_pt.param_set,
                          "values": _values(best_pt, names), "success": best_pt.success,
                          "f_max_over_g": best_pt.f_max_mean, "preset": str(preset)}
    return result


def _markdown(rows, meta, pts, per_object, best_pt, how, objective, names, files) -> str:
    def distinct(col):
        return ", ".join(str(v) for v in dict.fromkeys(r[col] for r in rows))

    errors = [r for r in rows if r.get("error")]
    lines = ["# Sweep report", ""]
    if meta.get("source"):
        lines.append(f"Sweep file: `{meta['source']}`; base parameters: {meta.get('base', '-')};"
                     f" search: {meta.get('search', {}).get('kind', '-')}.")
    lines += [
        f"{len(rows)} episodes ({len(errors)} with an error), {len(pts)} configurations "
        f"(method x parameter set); objects: {distinct('object')}; methods: "
        f"{distinct('method')}; scenarios: {distinct('scenario')}; rigs: {distinct('rig')}; "
        f"seeds: {distinct('seed')}.",
        "",
        f"Objective: **{objective.kind}**"
        + (f" (min_success {objective.min_success:.0%})" if objective.kind == "f_max" else "")
        + f": {how}.",
        "",
    ]
    if best_pt is not None:
        lines += [
            f"**Best**: {best_pt.method}, {_values(best_pt, names)}: success "
            f"{_cell(best_pt.success, True)} (public {_cell(best_pt.success_public, True)}), "
            f"F_max/G {_cell(best_pt.f_max_mean)} (median {_cell(best_pt.f_max_median)}), "
            f"{best_pt.ok} episodes. Preset: `{BEST_PRESET}` (`--params {BEST_PRESET}`, or "
            "the console's `--presets` folder).",
            "",
        ]
    lines += ["Success counts the episodes that ran; F_max/G is over those episodes too.", "",
              "## Parameter sets", "", "![Pareto front](pareto.png)", "",
              "| method | parameters | n | errors | success | public | F_max/G mean | "
              "F_max/G median | F_peak/G mean | Pareto |", "|" + "---|" * 10]
    order = sorted(pts, key=lambda p: (-p.pareto, -_nan0(p.success), _naninf(p.f_max_mean)))
    for p in order:
        mark = "**yes**" if p is best_pt else ("yes" if p.pareto else "")
        lines.append(f"| {p.method} | {_values(p, names)} | {p.n} | {p.errors} | "
                     f"{_cell(p.success, True)} | {_cell(p.success_public, True)} | "
                     f"{_cell(p.f_max_mean)} | {_cell(p.f_max_median)} | "
                     f"{_cell(p.f_peak_mean)} | {mark} |")
    lines += ["", "## Per object", ""]
    for obj, opts in per_object.items():
        lines += [f"### {obj}", "", f"![{obj}](pareto_{_slug(obj)}.png)", "",
                  "| method | parameters | n | errors | success | F_max/G mean | Pareto |",
                  "|" + "---|" * 7]
        for p in sorted(opts, key=lambda p: (-p.pareto, -_nan0(p.success),
                                             _naninf(p.f_max_mean))):
            lines.append(f"| {p.method} | {_values(p, names)} | {p.n} | {p.errors} | "
                         f"{_cell(p.success, True)} | {_cell(p.f_max_mean)} | "
                         f"{'yes' if p.pareto else ''} |")
        lines.append("")
    if errors:
        lines += ["## Errors", "", "| object | method | scenario | rig | seed | parameters | "
                  "error |", "|" + "---|" * 7]
        for r in errors[:50]:
            err = str(r["error"]).replace("|", "\\|")[:300]
            lines.append(f"| {r['object']} | {r['method']} | {r['scenario']} | {r['rig']} | "
                         f"{r['seed']} | {r.get('param_label', '')} | {err} |")
        if len(errors) > 50:
            lines.append(f"\n... and {len(errors) - 50} more (the `error` column).")
        lines.append("")
    lines += ["Files: " + ", ".join(f"`{Path(f).name}`" for f in files), ""]
    return "\n".join(lines)


def _nan0(x: float) -> float:
    return x if math.isfinite(x) else -1.0


def _naninf(x: float) -> float:
    return x if math.isfinite(x) else math.inf
