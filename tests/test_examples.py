"""The Python examples under examples/ run as documented (short episodes, files to tmp)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from tacdexgrasp.control import registry

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str):
    """The example `name` as a module (its main() not run)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    tested = {"episode_forces", "custom_object_and_method", "recording_whatif"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_episode_forces_plots_the_episodes_forces(tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    example = load("episode_forces")
    runs, original = [], example.run
    monkeypatch.setattr(example, "run", lambda *a: runs.append(original(*a)) or runs[-1])
    out = tmp_path / "forces.png"
    example.main(["--object", "white_box", "--out", str(out)])
    assert "white_box / robust / lift_hold: success True" in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    ((result, times, stages, targets, measured),) = runs
    assert len(times) == targets.shape[0] == measured.shape[0] and targets.shape[1] == 4
    assert stages[0] != stages[-1] and result.success
    carried = [s == "transport" for s in stages]
    assert measured[carried].sum(axis=1).min() > 0.3  # [N] the object is held while carried
    assert (measured >= -1e-9).all()  # normal forces press


def test_custom_object_and_method_runs_the_composed_blocks(monkeypatch, capsys):
    monkeypatch.setattr(registry, "COMPOSITIONS", dict(registry.COMPOSITIONS))
    example = load("custom_object_and_method")
    example.main([])
    text = capsys.readouterr().out
    assert "method robust-estimate: estimator RobustEstimator, allocator ConeAllocation" in text
    assert "Mug (120 g), lift_hold: success" in text
    assert "robust-estimate" in registry.COMPOSITIONS


def test_recording_whatif_records_reads_and_replays(tmp_path, capsys):
    load("recording_whatif").main(["--dir", str(tmp_path), "--set", "beta2=0.05"])
    text = capsys.readouterr().out
    (recording,) = tmp_path.glob("*.rrd")
    assert text.startswith(f"{recording.name}: ")
    assert "parameters changed: beta2 0.01 -> 0.05" in text
    assert "peak summed target force:" in text


def test_the_readme_python_example_runs(capsys):
    readme = (EXAMPLES.parent / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].startswith("True ") and " done " in lines[-2]
