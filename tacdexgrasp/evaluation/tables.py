"""The bench's tables: Table I (per category and method) and Table II (per object), as
markdown rows and CSV, from the episodes' results (`bench.run_bench` writes them)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tacdexgrasp.objects import BUILTIN_OBJECTS, CATEGORIES, PAPER_OBJECTS
from tacdexgrasp.runtime.metrics import EpisodeResult

METHOD_TITLES = {
    "robust": "TacDexGrasp-R (improved)",
    "cop": "COP",
    "bodex": "BODex",
    "no-pid": "w/o PID",
    "no-socp": "w/o SOCP",
    "tacdexgrasp": "TacDexGrasp",
}
"""Each method's column title in the tables."""


def display_name(name: str) -> str:
    spec = BUILTIN_OBJECTS.get(name)
    return spec.display_name if spec is not None else name


def _stats(results: list[EpisodeResult]) -> dict[str, float]:
    """Means of both F/G readings, of F_max over its floor (where known) and both success
    rates (NaN without results)."""
    if not results:
        nan = float("nan")
        return {"n": 0, "f_max": nan, "f_peak": nan, "f_floor": nan, "success": nan,
                "success_public": nan}
    return {
        "n": len(results),
        "f_max": float(np.mean([r.f_max_over_g for r in results])),
        "f_peak": float(np.mean([r.f_peak_contact_over_g for r in results])),
        "f_floor": _finite_mean([r.f_max_over_floor for r in results]),
        "success": float(np.mean([r.success for r in results])),
        "success_public": float(np.mean([r.success_public for r in results])),
    }


def _mean_cell(values, fmt: str = "{:.2f}", none: str = "-") -> str:
    """The mean of the finite values, formatted; `none` when there is none (a method that
    makes no such estimate, e.g. COP's mu~)."""
    mean = _finite_mean(values)
    return fmt.format(mean) if np.isfinite(mean) else none


def _finite_mean(values) -> float:
    """The mean of the finite values (NaN when there is none)."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _categories(results: list[EpisodeResult]) -> list[str]:
    present = {r.category for r in results}
    return [c for c in CATEGORIES if c in present] + sorted(present - set(CATEGORIES))


def table_one(results: list[EpisodeResult], methods) -> list[list[str]]:
    """Rows: categories present and total; columns: methods; cells
    'F_max/G (F_peak/G) [F_max/floor] / success % (public success %)'."""
    rows = [["Object"] + [METHOD_TITLES.get(m, m) for m in methods]]
    for cat in (*_categories(results), "total"):
        row = [cat.capitalize()]
        for m in methods:
            sel = [r for r in results if r.method == m and (cat == "total" or r.category == cat)]
            st = _stats(sel)
            row.append(
                f"{st['f_max']:.2f} ({st['f_peak']:.2f}) [{st['f_floor']:.2f}] / "
                f"{st['success'] * 100:.0f}% ({st['success_public'] * 100:.0f}%)"
            )
        rows.append(row)
    return rows


def table_one_csv(results: list[EpisodeResult], methods, scenario: str) -> list[list]:
    """Table I as numbers: one row per category (and total) and method."""
    rows: list[list] = []
    for cat in (*_categories(results), "total"):
        for m in methods:
            sel = [r for r in results if r.method == m and (cat == "total" or r.category == cat)]
            st = _stats(sel)
            rows.append([scenario, cat, m, st["n"], f"{st['f_max']:.4f}", f"{st['f_peak']:.4f}",
                         f"{st['success']:.4f}", f"{st['success_public']:.4f}",
                         f"{st['f_floor']:.4f}"])
    return rows


TABLE_ONE_CSV_HEAD = ["scenario", "category", "method", "episodes", "f_max_over_g",
                      "f_peak_contact_over_g", "success_rate", "success_public_rate",
                      "f_max_over_floor"]


def _objects_in(results: list[EpisodeResult], objects: Sequence[str] | None) -> list[str]:
    present = list(dict.fromkeys(r.object for r in results))
    order = list(objects) if objects is not None else list(PAPER_OBJECTS)
    return [o for o in order if o in present] + [o for o in present if o not in order]


def table_two(results: list[EpisodeResult], method: str = "tacdexgrasp",
              objects: Sequence[str] | None = None) -> list[list[str]]:
    """Per object for one method: G~/G, mu~/mu, F_max/G, F_peak/G (means), successes under
    ours and the public thresholds, and the smallest grip capacity of the object's planned
    grasps over its weight (`EpisodeResult.grip_capacity_over_g`: below 1 no controller holds
    it with that grasp), how many episodes were holdable (`EpisodeResult.holdable`) and the
    successes among those (a failure there is the controller's), and the centre-of-mass
    probe's mean |error| against the truth with the regrasps it made in all (`com_cell`).
    objects: the row order (default the paper's)."""
    rows = [["Category", "Object", "G~/G", "mu~/mu", "F_max/G", "F_peak/G", "F_max/floor",
             "Success (#/K)", "Public (#/K)", "Capacity/G (min)", "Holdable (#/K)",
             "Success if holdable", "COM err [mm] (regrasps)", "Grasp families"]]
    for name in _objects_in([r for r in results if r.method == method], objects):
        sel = [r for r in results if r.method == method and r.object == name]
        rows.append([
            sel[0].category,
            display_name(name),
            _mean_cell([r.g_est_over_g for r in sel]),
            _mean_cell([r.mu_est_over_mu for r in sel]),
            f"{np.mean([r.f_max_over_g for r in sel]):.2f}",
            f"{np.mean([r.f_peak_contact_over_g for r in sel]):.2f}",
            _mean_cell([r.f_max_over_floor for r in sel]),
            f"{sum(r.success for r in sel)}/{len(sel)}",
            f"{sum(r.success_public for r in sel)}/{len(sel)}",
            _least([r.grip_capacity_over_g for r in sel], "{:.2f}"),
            *_holdable_cells(sel),
            com_cell(sel),
            family_cell(sel),
        ])
    return rows


def family_counts(results: list[EpisodeResult]) -> dict[str, int]:
    """How many episodes planned each grasp family (`EpisodeResult.grasp_family`; "none"
    where no grasp was planned)."""
    counts: dict[str, int] = {}
    for r in results:
        key = r.grasp_family or "none"
        counts[key] = counts.get(key, 0) + 1
    return counts


def family_cell(results: list[EpisodeResult]) -> str:
    """Table II's family cell: e.g. "top 4, lateral 1"."""
    return ", ".join(f"{f} {n}" for f, n in family_counts(results).items())


def _com_numbers(results: list[EpisodeResult]) -> tuple[float, int, int]:
    """(mean |com_error| [m] over the episodes whose probe concluded (NaN when none), how
    many those are, the regrasps of all episodes together)."""
    errors = [abs(r.com_error) for r in results if np.isfinite(r.com_error)]
    mean = float(np.mean(errors)) if errors else float("nan")
    return mean, len(errors), sum(int(r.regrasps) for r in results)


def com_cell(results: list[EpisodeResult]) -> str:
    """Table II's centre-of-mass cell: mean |error| [mm] (regrasps in all); "-" when no
    probe concluded (a method or object that is not probed)."""
    mean, n, regrasps = _com_numbers(results)
    return "-" if n == 0 else f"{mean * 1000:.1f} ({regrasps})"


def _holdable_counts(results: list[EpisodeResult]) -> tuple[int, int, int]:
    """(episodes with a known capacity, holdable ones, successes among the holdable)."""
    known = [r for r in results if r.holdable is not None]
    held = [r for r in known if r.holdable]
    return len(known), len(held), sum(r.success for r in held)


def _holdable_cells(results: list[EpisodeResult]) -> list[str]:
    known, held, won = _holdable_counts(results)
    if not known:
        return ["-", "-"]
    return [f"{held}/{known}", f"{won}/{held}" if held else "-"]


def _least(values, fmt: str, none: str = "-") -> str:
    """The smallest finite value, formatted; `none` when there is none."""
    finite = [v for v in values if np.isfinite(v)]
    return fmt.format(min(finite)) if finite else none


TABLE_TWO_CSV_HEAD = ["scenario", "method", "category", "object", "g_est_over_g",
                      "mu_est_over_mu", "f_max_over_g", "f_peak_contact_over_g", "successes",
                      "successes_public", "episodes", "grip_capacity_over_g_min",
                      "capacity_known", "holdable", "successes_holdable", "f_max_over_floor",
                      "com_abs_error_mean", "com_probed", "regrasps", "grasp_families"]


def table_two_csv(results: list[EpisodeResult], method: str, scenario: str,
                  objects: Sequence[str] | None = None) -> list[list]:
    """Table II as numbers: one row per object for `method`."""
    rows: list[list] = []
    for name in _objects_in([r for r in results if r.method == method], objects):
        sel = [r for r in results if r.method == method and r.object == name]
        rows.append([
            scenario, method, sel[0].category, name,
            _mean_cell([r.g_est_over_g for r in sel], "{:.4f}", ""),
            _mean_cell([r.mu_est_over_mu for r in sel], "{:.4f}", ""),
            f"{np.mean([r.f_max_over_g for r in sel]):.4f}",
            f"{np.mean([r.f_peak_contact_over_g for r in sel]):.4f}",
            sum(r.success for r in sel), sum(r.success_public for r in sel), len(sel),
            _least([r.grip_capacity_over_g for r in sel], "{:.4f}", none=""),
            *_holdable_counts(sel),
            _mean_cell([r.f_max_over_floor for r in sel], "{:.4f}", ""),
            *_com_csv(sel),
            " ".join(f"{f}:{n}" for f, n in family_counts(sel).items()),
        ])
    return rows


def _com_csv(results: list[EpisodeResult]) -> list:
    mean, n, regrasps = _com_numbers(results)
    return [f"{mean:.5f}" if n else "", n, regrasps]


EPISODE_CSV_FIELDS = ("scenario", "seed", "object", "category", "method", "rig", "success",
                      "success_public", "f_max_over_g", "f_peak_contact_over_g", "g_est_over_g",
                      "mu_est_over_mu", "max_slip", "max_rotation_deg", "lifted", "mass",
                      "friction", "failure_reason", "failure_reason_public",
                      "grip_capacity_over_g", "force_floor_over_g", "f_max_over_floor",
                      "com_estimate", "com_error", "regrasps", "com_time_added")
"""Columns of episodes.csv: one row per episode (max_slip [m], max_rotation_deg [deg],
mass [kg], com_estimate and com_error [m], com_time_added [s])."""


def markdown(rows: list[list[str]]) -> str:
    """A markdown table; the first row is the header."""
    head, *body = rows
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def write_csv(path: Path, rows: list[list]) -> None:
    """Write rows (the first one the header) to a CSV file."""
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
