"""Parameter sweeps on Ray: many episodes over parameter sets, objects, methods, scenarios,
rigs and seeds; results in Parquet, one row per episode; a report with the Pareto front of
success against F_max/G and the best preset.

- `spec`: the sweep file (TOML): `load_sweep(path)` checks it whole before anything runs.
- `runner`: `run_sweep(spec, out, workers=...)` runs each episode as one Ray task
  (`evaluation.bench.run_job`, the same episode as `tacdexgrasp run`), appends the rows to
  `out/results.parquet` as they finish and resumes from it.
- `results`: the Parquet schema and file.
- `report`: `write_report(results, out)`: summary.md, the Pareto plots, best_preset.json.

Ray and pyarrow are the `sweep` extra (`pip install -e ".[sweep]"`); they are imported only
when a sweep runs or a report is written. The file format: docs/sweep.md.
"""

from tacdexgrasp.sweep.spec import SweepFileError, SweepSpec, load_sweep, parse_sweep

__all__ = ["SweepFileError", "SweepSpec", "load_sweep", "parse_sweep"]
