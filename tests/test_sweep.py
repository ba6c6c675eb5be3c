"""Parameter sweeps (tacdexgrasp.sweep, `tacdexgrasp sweep`).

Without Ray: sweep files are checked whole (one error line, exit status 2, before Ray
starts), grids and random searches expand as documented, the base install imports without
Ray and `sweep` without it says how to install it, and the report's objectives pick the
documented parameter sets.

With Ray (skipped without it): a real two-worker local sweep of 2 parameter values x 2
objects x 1 seed (short episodes: lift and hold on the ideal rig), plus an object that
cannot be built (a soft strip MuJoCo refuses: its episodes raise inside their tasks). It is
stopped after 3 episodes (max_episodes), resumed by the CLI and stopped by a SIGTERM after
one more episode (exit status 143), then finished; no finished episode runs twice, the
failing episodes are rows with their error, and the report writes the plots and a best
preset that --params and the console's preset loader accept.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from app.cli import main
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.sweep import load_sweep, parse_sweep

SWEEP = """
objects = ["white_box", "my_box.toml", "strip.toml"]
methods = ["robust"]
scenarios = ["lift_hold"]
rigs = ["ideal"]
seeds = [0]

[params]
beta1 = [0.02, 0.2]

[objective]
kind = "success"
"""

MY_BOX = """
name = "my_box"
category = "rigid"
shape = "box"
size = [0.05, 0.05, 0.06]
mass = 0.08
friction = 0.8
"""

STRIP = """
# a valid object file that MuJoCo cannot build: its flex grid is finer than the strip is thick
name = "soft_strip"
category = "deformable"
shape = "box"
size = [0.5, 0.005, 0.005]
mass = 0.05
friction = 0.8
deformable = true
stiffness = 8000.0
"""


def _sweep_dir(tmp_path: Path) -> Path:
    (tmp_path / "my_box.toml").write_text(MY_BOX)
    (tmp_path / "strip.toml").write_text(STRIP)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path / "sweep.toml"


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("tacdexgrasp sweep: error: "), lines[0]
    return lines[0]


BAD = [
    ('objects = ["tissue"]\n[params]\nbeta1 = [0.1]', "seeds", "a list of seeds"),
    ('objects = ["tissue"]\nseeds = [0]\n[params]\nbetaa = [0.1]', "params.betaa", "beta1"),
    ('objects = ["tissue"]\nseeds = [0]\n[params]\nbeta1 = [0.1, 20.0]', "params.beta1",
     "[0, 10]"),
    ('objects = ["tissue"]\nseeds = [0]\n[params]\nbeta1 = {low = 0.1, high = 11.0, num = 2}',
     "params.beta1", "[0, 10]"),
    ('objects = ["tisue"]\nseeds = [0]', "objects", "tissue"),
    ('objects = ["tissue"]\nmethods = ["fancy"]\nseeds = [0]', "methods", "tacdexgrasp"),
    ('objects = ["tissue"]\nrigs = ["wobbly"]\nseeds = [0]', "rigs", "realistic"),
    ('objects = ["tissue"]\nscenarios = ["juggle"]\nseeds = [0]', "scenarios", "lift_hold"),
    ('objects = ["tissue"]\nseeds = [0]\n[search]\nkind = "random"', "search.samples", "samples"),
    ('objects = ["tissue"]\nseeds = [0]\n[params]\ngamma_low = [0.0, 3.0]', "params",
     "gamma_low"),
    ('objetcs = ["tissue"]\nseeds = [0]', "unknown field 'objetcs'", "objects"),
]


@pytest.mark.parametrize(("text", "field", "valid"), BAD)
def test_bad_sweep_files_give_one_line_before_ray_starts(text, field, valid, tmp_path, capsys,
                                                         monkeypatch):
    import tacdexgrasp.sweep.runner as runner

    def no_ray(*args, **kwargs):
        raise AssertionError("Ray started for a bad sweep file")

    monkeypatch.setattr(runner, "start_ray", no_ray)
    monkeypatch.setattr(runner, "run_sweep", no_ray)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    line = _one_error_line(capsys.readouterr().err)
    assert code == 2
    assert f"{path}: {field}" in line and valid in line, line
    assert not (tmp_path / "out").exists()


def test_grids_ranges_and_random_search_expand_as_documented(tmp_path):
    spec = parse_sweep({
        "objects": ["tissue", "bottle"], "seeds": 3, "rigs": ["ideal", "realistic"],
        "scenarios": ["disturb"],
        "params": {"beta1": [0.02, 0.2], "allocator": {"beta2": {"low": 0.001, "high": 0.1,
                                                                  "num": 3, "log": True}}},
    })
    assert spec.seeds == (0, 1, 2) and len(spec.scenarios) == 6
    assert [ps.changes for ps in spec.param_sets][:3] == [
        {"beta1": 0.02, "beta2": 0.001}, {"beta1": 0.02, "beta2": 0.01},
        {"beta1": 0.02, "beta2": 0.1}]
    assert len(spec.tasks()) == spec.n_episodes == 6 * 2 * 6 * 2 * 3
    assert len({t.key for t in spec.tasks()}) == spec.n_episodes
    job = spec.tasks()[0].job()
    assert job.params.get("beta2") == 0.001 and job.rig == "ideal"

    random = {"objects": ["tissue"], "seeds": [0],
              "params": {"beta1": {"low": 0.01, "high": 1.0, "log": True},
                         "mu_window": {"low": 50, "high": 600}, "solver": ["socp", "pyramid"]},
              "search": {"kind": "random", "samples": 8, "seed": 3}}
    a, b = parse_sweep(random), parse_sweep(random)
    assert [p.key for p in a.param_sets] == [p.key for p in b.param_sets]  # seeded: resumable
    assert len(a.param_sets) == 8
    for ps in a.param_sets:
        assert 0.01 <= ps.changes["beta1"] <= 1.0
        assert isinstance(ps.changes["mu_window"], int) and 50 <= ps.changes["mu_window"] <= 600
        assert ps.changes["solver"] in ("socp", "pyramid")
    other = parse_sweep({**random, "search": {"kind": "random", "samples": 8, "seed": 4}})
    assert [p.key for p in other.param_sets] != [p.key for p in a.param_sets]

    # the same parameters written two ways are one parameter set (one key)
    flat = parse_sweep({"objects": ["tissue"], "seeds": [0], "params": {"beta1": 0.05}})
    assert flat.param_sets[0].params == ControllerParams()
    # the examples the docs name are valid sweep files
    examples = sorted((Path(__file__).resolve().parents[1] / "examples").glob("sweep_*.toml"))
    assert examples
    for example in examples:
        assert load_sweep(example).n_episodes > 0
    # object files are found beside the sweep file
    path = _sweep_dir(tmp_path)
    spec = load_sweep(path)
    assert list(spec.objects) == ["white_box", "my_box", "soft_strip"]
    assert spec.objects["my_box"] == str(tmp_path / "my_box.toml")


def test_the_base_install_imports_without_ray_and_sweep_says_how_to_install(tmp_path, capsys,
                                                                            monkeypatch):
    code = ("import sys; sys.modules['ray'] = None; "
            "import tacdexgrasp.sweep, tacdexgrasp.sweep.runner, tacdexgrasp.sweep.report; "
            "from app.cli import build_parser; build_parser().parse_args(['run']); print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    code = main(["sweep", str(_sweep_dir(tmp_path)), "--out", str(tmp_path / "out")])
    line = _one_error_line(capsys.readouterr().err)
    assert code == 2 and "Ray is not installed" in line and 'pip install -e ".[sweep]"' in line


def _result(success: bool, f: float):
    from tacdexgrasp.runtime.metrics import EpisodeResult

    return EpisodeResult(
        object="tissue", category="rigid", method="robust", success=success,
        failure_reason="" if success else "slipped", f_max_over_g=f, f_peak_contact_over_g=f / 2,
        success_public=success, failure_reason_public="", g_est_over_g=1.0,
        mu_est_over_mu=1.0, max_slip=0.0, max_rotation_deg=0.0, lifted=True, criteria={},
        criteria_public={}, mass=0.1, friction=0.5)


def test_the_report_picks_by_objective(tmp_path):
    pytest.importorskip("pyarrow")
    from tacdexgrasp.sweep.report import best, points, write_report
    from tacdexgrasp.sweep.results import ResultsFile, episode_row, read_rows
    from tacdexgrasp.sweep.spec import Objective

    # (success rate over 10 seeds, F_max/G): A, B and C form the front; D is dominated by B
    figures = {0.02: (1.0, 3.0), 0.05: (0.5, 1.0), 0.1: (0.9, 1.5), 0.2: (0.5, 2.0)}
    spec = parse_sweep({"objects": ["tissue"], "seeds": 10,
                        "params": {"beta1": list(figures)}})
    store = ResultsFile(tmp_path, spec.meta())
    for t in spec.tasks():
        rate, f = figures[t.param_set.changes["beta1"]]
        store.add(episode_row(t, _result(t.seed < rate * 10, f), None, 1.0, 1.0, 1, "h"))
    error_task = parse_sweep({"objects": ["tissue"], "seeds": [99],
                              "params": {"beta1": 0.05}}).tasks()[0]
    store.add(episode_row(error_task, None, "ValueError: boom", 0.1, 0.1, 1, "h"))
    store.flush()
    rows, meta = read_rows(tmp_path)
    assert len(rows) == 41 and meta["swept"] == ["beta1"]
    pts = {p.rows[0]["param.beta1"]: p for p in points(rows)}
    assert pts[0.05].errors == 1 and pts[0.05].success == 0.5  # the error counts apart
    assert [b for b, p in pts.items() if p.pareto] == [0.02, 0.05, 0.1]

    def pick(kind, min_success=1.0):
        p, _ = best(list(pts.values()), Objective(kind, min_success))
        return p.rows[0]["param.beta1"]

    assert pick("success") == 0.02
    assert pick("f_max", 0.8) == 0.1 and pick("f_max", 0.4) == 0.05
    assert pick("f_max", 1.0) == 0.02
    assert pick("pareto") == 0.1  # the knee
    summary = write_report(tmp_path / "results.parquet", tmp_path / "rep", "pareto")
    assert summary["best"]["values"] == "beta1=0.1"
    assert ControllerParams.load(summary["best"]["preset"]).get("beta1") == 0.1


class _SigtermAt:
    """A thread that sends this process SIGTERM once `path` holds `rows` rows.

    `stop()` returns only when no signal can come any more: the check and the kill happen
    under one lock, and the thread is joined, so the caller may then put back a handler that
    would end the process (pytest's default)."""

    def __init__(self, rows: int, path: Path):
        self.rows, self.path = rows, path
        self.lock, self.done = threading.Lock(), False
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()

    def _watch(self):
        import pyarrow.parquet as pq

        while True:
            try:
                full = pq.read_metadata(self.path).num_rows >= self.rows
            except OSError:
                full = False
            with self.lock:
                if self.done:
                    return
                if full:
                    self.done = True
                    os.kill(os.getpid(), signal.SIGTERM)
                    return
            time.sleep(0.2)

    def stop(self):
        with self.lock:
            self.done = True
        self.thread.join()


def test_a_two_worker_sweep_resumes_reports_errors_and_writes_the_best_preset(tmp_path,
                                                                             capsys):
    ray = pytest.importorskip("ray")
    pytest.importorskip("pyarrow")
    from app.console.presets import PresetStore
    from tacdexgrasp.sweep.results import read_rows
    from tacdexgrasp.sweep.runner import run_sweep, start_ray

    path = _sweep_dir(tmp_path)
    out = tmp_path / "out"
    spec = load_sweep(path)
    assert spec.n_episodes == 6
    env, excepthook = dict(os.environ), sys.excepthook  # Ray's driver changes both
    started = start_ray(workers=2)  # the runs below use this local two-CPU instance
    try:
        first = run_sweep(spec, out, workers=2, max_episodes=3, stream=io.StringIO())
        assert (first["ran"], first["left"], first["workers"]) == (3, 3, 2)
        rows1, _ = read_rows(out / "results.parquet")
        assert len(rows1) == 3
        # SIGTERM once a fourth row is written: the CLI stops cleanly (exit status 143)
        previous = signal.signal(signal.SIGTERM, lambda *a: None)  # a late signal: harmless
        watcher = _SigtermAt(4, out / "results.parquet")
        try:
            code = main(["sweep", str(path), "--workers", "2", "--out", str(out),
                         "--no-progress"])
        finally:
            watcher.stop()  # no SIGTERM can come after this: pytest's handler would exit
            signal.signal(signal.SIGTERM, previous)
        assert code == 143 and "interrupted (SIGTERM)" in capsys.readouterr().err
        rows2, _ = read_rows(out / "results.parquet")
        assert 4 <= len(rows2) < 6 and rows2[:3] == rows1  # flushed on the interruption
        rest = run_sweep(spec, out, workers=2, stream=io.StringIO())
        assert (rest["ran"], rest["resumed"], rest["left"]) == (6 - len(rows2), len(rows2), 0)
        capsys.readouterr()
        code = main(["sweep", str(path), "--out", str(out), "--json"])
        assert code == 0 and '"ran": 0' in capsys.readouterr().out  # nothing left to run
        done, _ = read_rows(out / "results.parquet")
        retried = run_sweep(spec, out, workers=2, retry_errors=True, stream=io.StringIO())
        assert (retried["ran"], retried["errors"]) == (2, 2)  # only the two error rows ran
    finally:
        if started:
            ray.shutdown()
        os.environ.clear()
        os.environ.update(env)
        sys.excepthook = excepthook
    rows, meta = read_rows(out / "results.parquet")
    assert len(done) == 6 and done[:len(rows2)] == rows2  # no finished episode ran again
    ok = [r for r in done if not r["error"]]
    assert [r for r in rows if not r["error"]] == ok  # --retry-errors reran only the errors
    assert len(rows) == 6
    keys = {(r["param_set"], r["object"], r["method"], r["scenario"], r["rig"], r["seed"])
            for r in rows}
    assert keys == {t.key for t in spec.tasks()}
    errors = [r for r in rows if r["error"]]
    assert {r["object"] for r in errors} == {"soft_strip"} and len(errors) == 2
    for r in errors:
        assert "Spacing must be larger than geometry size" in r["error"]
        assert r["success"] is None and r["f_max_over_g"] is None
    ran = [r for r in rows if not r["error"]]
    assert {r["object"] for r in ran} == {"white_box", "my_box"}
    assert {r["param.beta1"] for r in ran} == {0.02, 0.2}
    for r in ran:
        assert isinstance(r["success"], bool) and r["f_max_over_g"] > 0
        assert r["wall_s"] > 0 and r["worker_pid"] > 0 and r["failure_reason"] is not None
        assert r["param.beta2"] == ControllerParams().get("beta2")
    assert len({r["worker_pid"] for r in rows}) >= 2  # two workers ran episodes at once
    assert meta["objective"]["kind"] == "success"

    report = tmp_path / "report"
    code = main(["sweep", "report", str(out / "results.parquet"), "--out", str(report),
                 "--json"])
    assert code == 0
    for name in ("pareto.png", "pareto_white_box.png", "pareto_my_box.png"):
        assert (report / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (report / "summary.md").read_text()
    assert "## Errors" in text and "Spacing must be larger" in text and "beta1=0.02" in text
    best = ControllerParams.load(report / "best_preset.json")  # what --params reads
    assert best == PresetStore(report).load("best_preset").params  # the console's loader
    assert best.get("beta1") in (0.02, 0.2)
    assert best == ControllerParams().with_changes(beta1=best.get("beta1"))
