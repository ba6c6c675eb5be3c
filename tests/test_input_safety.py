"""No input ends in a traceback, no interrupted run loses its work, every JSON is JSON.

Each group of issue 26, as a new user meets it: deeply nested and mistyped files through
the one safe loader (object, preset, grasp, sweep and rig files, `whatif --params`), numeric
options out of range, busy ports, sweeps sized before anything is built, the bench and the
fault bench streaming their rows and resuming (also after a real SIGTERM), incomplete
recordings in `whatif` and `replay`, strict JSON, signals during start-up, a flat mesh.
Episodes are synthetic here (the bench tests' fake `run_group`), so the file runs in well
under a minute.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from tacdexgrasp.core import strict_json
from tacdexgrasp.evaluation import bench, fault_bench
from tacdexgrasp.objects import get_object

ROOT = Path(__file__).resolve().parents[1]
GRASP = ROOT / "tests" / "data" / "backends_white_box_grasp.json"
DEEP = 50_000


def strict_loads(text: str):
    """json.loads that refuses NaN and Infinity, as a strict parser does."""

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def one_line(err: str, command: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"tacdexgrasp {command}: error: "), lines[0]
    return lines[0]


def cli(capsys, *argv) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def _object_toml(**changes) -> str:
    fields = {"name": '"thing"', "category": '"rigid"', "shape": '"box"',
              "size": "[0.05, 0.05, 0.05]", "mass": "0.05", "friction": "0.7", **changes}
    return "".join(f"{k} = {v}\n" for k, v in fields.items())


# -- 1. one safe loader ----------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_deeply_nested_files_are_one_line_in_every_loader(tmp_path, capsys, suffix):
    deep = tmp_path / f"deep{suffix}"
    deep.write_text("[" * DEEP if suffix == ".json" else "a = " + "[" * DEEP)
    cases = [(["run", "--params", str(deep)], "run", "preset")]
    cases.append((["run", "--object", str(deep)], "run", "object file"))
    if suffix == ".json":
        cases.append((["run", "--grasp", str(deep)], "run", "grasp file"))
    else:
        cases.append((["hardware", "check", "--rig-config", str(deep)], "hardware", "rig config"))
        sweep = tmp_path / "sweep.toml"
        sweep.write_text(f'objects = ["tissue"]\nseeds = 1\n[params]\nbeta1 = {"[" * DEEP}\n')
        cases.append((["sweep", str(sweep)], "sweep", str(sweep)))
    for argv, command, what in cases:
        code, err = cli(capsys, *argv)
        line = one_line(err, command)
        assert code == 2 and what in line and "nested more than 32 levels" in line, line
    from tacdexgrasp.whatif.preset import whatif_params
    from tacdexgrasp.whatif.replay import WhatIfError

    with pytest.raises(WhatIfError, match="nested more than 32 levels"):  # whatif --params
        whatif_params(str(deep), None)


@pytest.mark.parametrize("content, words", [
    ({"robust": {"mu_hold_settled": "no"}}, ["mu_hold_settled must be true or false", "'no'"]),
    ({"tracker": {"pid_abduction": 1}}, ["pid_abduction must be true or false"]),
    ({"allocator": {"solver": ["socp"]}}, ["solver must be a string"]),
    ('{"allocator": {"beta1": NaN}}', ["'allocator.beta1'", "must be finite"]),
    ('{"closing": {"n1": 1' + "0" * 30 + "}}", ["'closing.n1'", "beyond 64 bits"]),
])
def test_preset_types_are_checked(tmp_path, capsys, content, words):
    path = tmp_path / "p.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    code, err = cli(capsys, "run", "--params", str(path))
    line = one_line(err, "run")
    assert code == 2 and str(path) in line
    for word in words:
        assert word in line, (word, line)


def test_object_files_name_the_file_and_the_field(tmp_path, capsys):
    cases = {
        "display.toml": (_object_toml(display_name="{a = 1}"), "'display_name' must be a string"),
        "size.toml": (_object_toml(size='"abc"'), "'size' must be a list of numbers"),
        "mesh.toml": (_object_toml(mesh_path="3"), "'mesh_path' must be a file path"),
        "inf.toml": (_object_toml(mass="inf"), "field 'mass' is inf; numbers must be finite"),
    }
    for name, (text, why) in cases.items():
        (tmp_path / name).write_text(text)
        code, err = cli(capsys, "run", "--object", str(tmp_path / name))
        line = one_line(err, "run")
        assert code == 2 and name in line and why in line, line
    (tmp_path / "latin1.toml").write_bytes(_object_toml(name='"caf\xe9"').encode("latin-1"))
    code, err = cli(capsys, "run", "--object", str(tmp_path / "latin1.toml"))
    line = one_line(err, "run")
    assert code == 2 and "latin1.toml" in line and "not UTF-8 text (byte 0xe9" in line


def test_grasp_files_check_types_and_ranges(tmp_path, capsys):
    good = json.loads(GRASP.read_text())
    wrist = [0.0, 0.0, 0.25, 1.0, 0.0, 0.0, 0.0]
    cases = {
        "names.json": ({**good, "joint_names": 5}, "'joint_names' must list the LEAP order"),
        "huge.json": ({**good, "q_pregrasp": wrist[:3] + [1e308] * 4 + good["q_pregrasp"][-16:]},
                      "number 4 is 1e+308; every number must lie in [-10, 10]"),
    }
    for name, (data, why) in cases.items():
        (tmp_path / name).write_text(json.dumps(data))
        code, err = cli(capsys, "run", "--grasp", str(tmp_path / name))
        line = one_line(err, "run")
        assert code == 2 and name in line and why in line, line


def test_rig_files_go_through_the_same_loader(tmp_path):
    from tacdexgrasp.backends.rig_config import RigConfigError, load_rig_config

    (tmp_path / "nan.toml").write_text("[hand]\nwatchdog_s = nan\n")
    with pytest.raises(RigConfigError, match="'hand.watchdog_s' is nan; numbers must be finite"):
        load_rig_config(tmp_path / "nan.toml")
    (tmp_path / "bytes.toml").write_bytes(b"[hand]\nport = \"\xff\"\n")
    with pytest.raises(RigConfigError, match="bytes.toml.*not UTF-8 text"):
        load_rig_config(tmp_path / "bytes.toml")


# -- 2. numeric options ----------------------------------------------------------------------
@pytest.mark.parametrize("argv, option", [
    (["run", "--seed", "-1"], "--seed"),
    (["run", "--fault-onset", "inf"], "--fault-onset"),
    (["run", "--force-scale", "nan"], "--force-scale"),
    (["bench", "--workers", "0"], "--workers"),
    (["hardware", "check", "--rig-config", "x.toml", "--seconds", "nan"], "--seconds"),
    (["hardware", "tac3d-listen", "--port", "70000"], "--port"),
    (["hardware", "tac3d-listen", "--port", "-1"], "--port"),
    (["hardware", "tac3d-listen", "--timeout", "nan"], "--timeout"),
    (["console", "--port", "70000"], "--port"),
    (["replay", "x.rrd", "--port", "70000"], "--port"),
    (["sweep", "x.toml", "--max-episodes", "-3"], "--max-episodes"),
])
def test_numeric_options_are_bounded_and_name_the_option(capsys, argv, option):
    code, err = cli(capsys, *argv)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"tacdexgrasp {argv[0]}") and f"error: {option}: must be" in err


def test_a_busy_port_is_an_error_and_port_zero_any_free_one(capsys):
    from app.console.ports import check_port

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        code, err = cli(capsys, "console", "--port", str(busy))
        line = one_line(err, "console")
        assert code == 2 and f"--port {busy}: cannot serve on 127.0.0.1:{busy}" in line
        assert "--port 0 for any free one" in line
        with pytest.raises(ValueError, match=f"--port {busy}"):
            check_port("127.0.0.1", busy)  # the replay's check, before the file is read
    check_port("127.0.0.1", 0)


# -- 3. sweeps are sized first ---------------------------------------------------------------
def test_sweeps_are_sized_before_anything_is_built():
    from tacdexgrasp.sweep import parse_sweep
    from tacdexgrasp.sweep.spec import MAX_EPISODES, SweepFileError

    base = {"objects": ["tissue"], "seeds": 1}
    cases = [
        ({"params": {"beta1": {"low": 0.01, "high": 0.1, "num": 10**12}}}, "num = N"),
        ({"params": {"beta1": {"low": 0.01, "high": 0.1, "num": 2_000_000}}}, "num = N"),
        ({"search": {"kind": "random", "samples": 10**8},
          "params": {"beta1": {"low": 0.01, "high": 0.1}}}, "samples = N"),
        ({"seeds": 1_000_000}, "the sweep has 1000000 episodes"),
        ({"seeds": 10**13}, "a count must be in"),
        ({"params": {"beta1": [0.01, 0.02, 0.05, 0.1], "beta2": [0.001, 0.01, 0.1]},
          "seeds": 2000}, f"the sweep has 24000 episodes (12 params x 1 rigs x 1 scenarios x "
         f"1 methods x 1 objects x 2000 seeds), more than the {MAX_EPISODES} allowed"),
    ]
    for changes, why in cases:
        t0 = time.perf_counter()
        with pytest.raises(SweepFileError) as info:
            parse_sweep({**base, **changes}, "s.toml")
        assert why in str(info.value), str(info.value)
        assert time.perf_counter() - t0 < 2.0  # refused before a grid or a seed list exists
    spec = parse_sweep({**base, "seeds": 30_000}, "s.toml", max_episodes=30_000)
    assert spec.n_episodes == 30_000  # --max-episodes allows it


# -- 4. the bench streams and resumes --------------------------------------------------------
def _fake_group(calls, stop_after=None):
    """A fake bench.run_group: synthetic episodes; raises KeyboardInterrupt (as the SIGTERM
    handler does) once `stop_after` episodes ran."""
    from test_bench import _random_forces, synthetic_episode

    def run(jobs):
        out = []
        for job in jobs:
            if stop_after is not None and len(calls) >= stop_after:
                raise KeyboardInterrupt("SIGTERM")
            calls.append(job)
            rng = np.random.default_rng(job.seed)
            out.append(synthetic_episode(_random_forces(rng, 10), spec=get_object(job.object),
                                         method=job.method, rig=job.rig))
        return out

    return run


def test_the_bench_streams_rows_and_resumes_only_what_is_missing(monkeypatch, tmp_path, capsys):
    out = tmp_path / "out"
    calls: list = []
    monkeypatch.setattr(bench, "run_group", _fake_group(calls, stop_after=3))
    argv = dict(seeds=2, workers=1, methods=["tacdexgrasp"], objects=["apple", "bottle"],
                rig="ideal", progress=False)
    with pytest.raises(KeyboardInterrupt):
        bench.run_bench(out, **argv)
    rows = [strict_loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == 3 and len(calls) == 3  # every finished episode is on disk
    tables = (out / "tables.md").read_text()
    assert "Interrupted: 3 of 4 episodes ran" in tables and "| Rigid |" in tables
    with (out / "episodes.jsonl").open("a") as fh:
        fh.write('{"scenario": "transport", "seed": 1, "obj')  # a row cut by a SIGKILL
    ran_before = {(j.object, j.seed) for j in calls}
    calls.clear()
    monkeypatch.setattr(bench, "run_group", _fake_group(calls))
    summary = bench.run_bench(out, **argv)
    everything = {(o, s) for o in ("apple", "bottle") for s in range(2)}
    assert [(j.object, j.seed) for j in calls] == sorted(everything - ran_before)  # only that
    assert summary["episodes"] == 4 and summary["resumed"] == 3
    rows = [strict_loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [(r["object"], r["seed"]) for r in rows] == [
        ("apple", 0), ("apple", 1), ("bottle", 0), ("bottle", 1)]  # table order, no torn line
    assert "Interrupted" not in (out / "tables.md").read_text()
    calls.clear()
    bench.run_bench(out, **{**argv, "rig": "realistic"})  # another rig: nothing to resume
    assert len(calls) == 4


def test_the_fault_bench_resumes_and_its_outcomes_sum_to_the_episodes(monkeypatch, tmp_path):
    outcomes = iter(["held", "failed", "dropped", "set down", "failed", "held"])
    calls: list = []

    def fake(job):
        if len(calls) == 4:
            raise KeyboardInterrupt("SIGTERM")
        calls.append(job)
        o = next(outcomes)
        return {"fault": job.fault, "object": job.object, "source": job.object,
                "scenario": job.scenario, "onset": job.onset, "seed": job.seed, "rig": job.rig,
                "method": job.method, "success": o == "held", "success_public": o == "held",
                "outcome": o, "failure_reason": "", "max_slip": float("nan"), "armed": True,
                "reported": True, "reported_kinds": [], "faults": [], "nonfinite_commands": 0,
                "wall_s": 0.0}

    monkeypatch.setattr(fault_bench, "run_fault_job", fake)
    kwargs = dict(faults=["dead_pad:index"], objects=["apple", "tissue", "white_box"],
                  workers=1, rig="ideal", progress=False)
    partial = tmp_path / "fault_episodes.partial.jsonl"
    with pytest.raises(KeyboardInterrupt):
        fault_bench.run_fault_bench(tmp_path, **kwargs)
    assert len(partial.read_text().splitlines()) == 4  # kept, strict JSON (NaN -> null)
    assert strict_loads(partial.read_text().splitlines()[0])["max_slip"] is None
    assert "Interrupted: 4 of 6 episodes ran" in (tmp_path / "faults.md").read_text()
    calls.append("sentinel")  # the fake raises no more
    summary = fault_bench.run_fault_bench(tmp_path, **kwargs)
    assert summary["episodes"] == 6 and summary["resumed"] == 4 and len(calls) == 7
    assert not partial.exists()
    head, *body = fault_bench.table(
        [strict_loads(x) for x in (tmp_path / "fault_episodes.jsonl").read_text().splitlines()],
        fault_bench.expand_faults(["dead_pad:index"]))
    cols = [head.index(c) for c in ("Held", "Set down", "Dropped", "Failed (not dropped)")]
    for row in body:
        n = int(row[1])
        assert sum(int(row[c].split("/")[0]) for c in cols) == n, row


CHILD_BENCH = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[1])
    from tacdexgrasp.evaluation import bench
    from test_input_safety import _fake_group
    fake = _fake_group([])
    def slow(jobs):
        time.sleep(0.4)
        return fake(jobs)
    bench.run_group = slow
    from app.cli import main
    sys.exit(main(sys.argv[2:]))
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_sigterm_or_sigkill_leave_the_bench_rows(tmp_path, sig):
    out = tmp_path / "out"
    argv = ["bench", "--out", str(out), "--objects", "apple", "bottle", "tissue", "--methods",
            "tacdexgrasp", "--seeds", "2", "--rig", "ideal", "--workers", "1"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", CHILD_BENCH, str(ROOT / "tests"), *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=ROOT)
    rows = out / "episodes.jsonl"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if rows.exists() and len(rows.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    kept = [strict_loads(line) for line in rows.read_text().splitlines()]  # none torn
    assert 2 <= len(kept) < 6
    if sig == signal.SIGKILL:  # nothing runs after a SIGKILL: the rows are what is left
        assert proc.returncode == -signal.SIGKILL
        return
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "tacdexgrasp bench: interrupted (SIGTERM)", err
    assert "Traceback" not in err
    assert f"Interrupted: {len(kept)} of 6 episodes ran" in (out / "tables.md").read_text()


# -- 5. incomplete recordings ----------------------------------------------------------------
def test_whatif_and_replay_say_a_recording_is_incomplete(tmp_path, capsys, monkeypatch):
    from test_recording import _synthetic

    from tacdexgrasp.recording.recorder import Recorder

    path = tmp_path / "full.rrd"
    # not compacted: blocks in tick order, the framing a SIGKILLed run leaves (a clean close
    # compacts the file)
    recorder = Recorder(path, flush_every=5, flush_interval=1e9, compact=False)
    for k in range(1, 81):
        recorder(_synthetic(k))
    recorder.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) // 2])  # as a SIGKILLed run leaves it
    assert main(["whatif", str(cut), "--json"]) == 0
    out = strict_loads(capsys.readouterr().out)
    assert out["recording_complete"] is False and 0 < out["ticks"] < 80
    assert f"the what-if covers the {out['ticks']} ticks read" in out["incomplete"]
    assert main(["whatif", str(cut)]) == 0
    assert "  notice: the recording is incomplete" in capsys.readouterr().out
    assert main(["whatif", str(path), "--json"]) == 0
    full = strict_loads(capsys.readouterr().out)
    assert full["recording_complete"] is True and full["incomplete"] == "" and full["ticks"] == 80

    from app.console import replay as replay_module

    def stop(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(replay_module.Replay, "run", stop)
    assert main(["replay", str(cut), "--port", "0"]) == 130  # stopped as by Ctrl-C
    captured = capsys.readouterr()
    assert "notice: the recording is incomplete" in captured.out and "read " in captured.out
    assert captured.err.strip() == "tacdexgrasp replay: interrupted (SIGINT)"


# -- 6. strict JSON --------------------------------------------------------------------------
def test_missing_values_are_null_in_strict_json(capsys):
    from app.cli import _print

    _print({"g_est_over_g": float("nan"), "mu_est_over_mu": np.float64("inf"), "n": 3}, True)
    assert strict_loads(capsys.readouterr().out) == {"g_est_over_g": None,
                                                     "mu_est_over_mu": None, "n": 3}
    text = strict_json.dumps({"a": np.array([1.0, np.nan]), "b": (np.int64(2), math.inf)})
    assert strict_loads(text) == {"a": [1.0, None], "b": [2, None]}


# -- 7. signals during start-up; 8. a flat mesh ----------------------------------------------
CHILD_CLI = textwrap.dedent("""
    import signal, sys
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    print("ready", flush=True)  # the interpreter has started; the command's start-up begins
    sys.argv = ["tacdexgrasp", *sys.argv[1:]]
    import runpy
    runpy.run_module("app.cli", run_name="__main__", alter_sys=True)
""")


@pytest.mark.parametrize("sig, after, status", [(signal.SIGINT, 0.2, 130),
                                                (signal.SIGTERM, 1.0, 143)])
def test_a_signal_during_start_up_is_one_line(sig, after, status):
    proc = subprocess.Popen([sys.executable, "-c", CHILD_CLI, "run"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(after)  # inside the imports (numpy, MuJoCo: seconds), or just after them
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    assert err.strip() in (f"tacdexgrasp: interrupted ({sig.name}) while starting",
                           f"tacdexgrasp run: interrupted ({sig.name})"), err


def test_after_start_up_ctrl_c_cleans_up_as_before(tmp_path):
    """The start-up handlers hand over: a Ctrl-C during the episode closes its recording."""
    folder = tmp_path / "rec"
    proc = subprocess.Popen([sys.executable, "-c", CHILD_CLI, "run", "--rig", "ideal",
                             "--scenario", "lift_hold", "--record", "--recordings", str(folder)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        deadline = time.monotonic() + 120
        while not list(folder.glob("*.rrd")) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "tacdexgrasp run: interrupted (SIGINT)", err
    from tacdexgrasp.recording import read_recording

    (path,) = folder.glob("*.rrd")
    assert read_recording(path).complete  # its end marker and footer are there


def test_a_flat_mesh_is_one_line_without_warnings(tmp_path):
    import trimesh

    flat = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0]],
                           [[0, 1, 2], [1, 3, 2]])
    flat.export(tmp_path / "flat.stl")
    (tmp_path / "flat.toml").write_text(_object_toml(shape='"mesh"', size="[1.0]",
                                                     mesh_path='"flat.stl"'))
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", "--object",
                           str(tmp_path / "flat.toml")], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    line = one_line(proc.stderr, "run")
    assert proc.returncode == 2 and "flat.stl' encloses no volume" in line


def test_the_fault_bench_refuses_a_preset_it_would_not_use(tmp_path, capsys):
    """`bench --faults` runs the default parameters: a --params given with it was silently
    ignored (two fault benches, with and without a preset, came out the same to the bit)."""
    from app.cli import main

    preset = tmp_path / "p.json"
    preset.write_text('{"robust": {"friction_press": 0.0}}')
    assert main(["bench", "--faults", "dead_pad", "--params", str(preset),
                 "--out", str(tmp_path / "out")]) == 2
    assert "--params: not used by the fault bench" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
