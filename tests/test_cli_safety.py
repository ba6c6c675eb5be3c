"""The command line as a user meets it when something is wrong: values outside their physical
range, wrist poses below the table, files that are no files, folders it may not write, a
broken mesh, and SIGTERM during a recorded run. Each ends in one line and a clear exit status
(2 for errors, 143 for SIGTERM), never a traceback or a hang."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from tacdexgrasp.hand.workspace import (
    WORKSPACE_MAX,
    WORKSPACE_MIN,
    check_wrist_position,
    clip_wrist_position,
)

ROOT = Path(__file__).resolve().parents[1]
GRASP = ROOT / "tests" / "data" / "backends_white_box_grasp.json"


def run_cli(capsys, *argv) -> tuple[int, str]:
    """`tacdexgrasp ARGV` in this process: (exit status, stderr)."""
    code = main(list(argv))
    return code, capsys.readouterr().err


def one_line_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("tacdexgrasp run: error: "), lines[0]
    return lines[0]


# -- bounds on what moves the hand --------------------------------------------------------------
@pytest.mark.parametrize(
    "preset, words",
    [
        ({"tracker": {"kp": 1000}}, ["kp must be in [0, 1]", "1000"]),
        ({"allocator": {"gamma_up": 1e6}}, ["gamma_up must be in [0.05, 3.5]"]),
        ({"estimator": {"mu_window": 1e9}}, ["mu_window must be in [1, 3000]"]),
        ({"n1": 100_000_000}, ["n1 must be in [1, 200]", "100000000"]),  # a flat old preset
        ({"tracker": {"kp": True}}, ["kp must be a number", "True"]),
        ({"closing": {"n1": 2.5}}, ["n1 must be a whole number"]),
    ],
)
def test_run_refuses_a_preset_outside_the_physical_ranges(tmp_path, capsys, preset, words):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(preset))
    code, err = run_cli(capsys, "run", "--params", str(path))
    line = one_line_error(err)
    assert code == 2
    for word in words:
        assert word in line, (word, line)


def test_run_refuses_presets_that_are_no_regular_files(tmp_path, capsys):
    os.mkfifo(tmp_path / "fifo.json")  # opening it would wait for a writer
    (tmp_path / "huge.json").write_text(" " * (64 * 1024 + 1))
    cases = [
        (tmp_path / "fifo.json", "not a regular file"),
        ("/dev/zero", "not a regular file"),  # endless
        (tmp_path, "not a regular file"),  # a folder
        (tmp_path / "huge.json", "more than the 65536 bytes"),
    ]
    for path, why in cases:
        code, err = run_cli(capsys, "run", "--params", str(path))
        assert code == 2 and why in one_line_error(err), (path, err)


def _grasp_file(tmp_path: Path, z: float, dz: float = 0.0) -> Path:
    data = json.loads(GRASP.read_text())
    data["q_pregrasp"][2] = z
    data["dq_grasp"][2] = dz
    path = tmp_path / "grasp.json"
    path.write_text(json.dumps(data))
    return path


def test_a_grasp_file_must_keep_the_wrist_in_the_workspace(tmp_path, capsys):
    code, err = run_cli(capsys, "run", "--grasp", str(_grasp_file(tmp_path, -0.5)))
    line = one_line_error(err)
    assert code == 2
    assert "field 'q_pregrasp'" in line and "z = -0.5 m" in line
    assert "z must be in [0.05, 0.6] m" in line
    # a pregrasp above the table whose grasp moves the wrist 0.4 m down, into the table
    code, err = run_cli(capsys, "run", "--grasp", str(_grasp_file(tmp_path, 0.2, -0.4)))
    line = one_line_error(err)
    assert code == 2 and "'q_pregrasp' + 'dq_grasp'" in line and "z = -0.2 m" in line


def test_the_workspace_box_holds_every_planned_pose_and_nothing_below_the_table():
    from tacdexgrasp.planning.grasp_file import load_grasp

    planned = load_grasp(GRASP)  # a grasp the planner made: the palm 0.21 m up
    check_wrist_position(planned.wrist.position)
    check_wrist_position((-0.30, 0.0, 0.30))  # the simulated hand's start pose
    for bad, axis in (((0, 0, -0.3), "z"), ((0, 0, 0.0), "z"), ((2.0, 0, 0.2), "x")):
        with pytest.raises(ValueError, match=rf"teleop {axis} = .* {axis} must be in \["):
            check_wrist_position(bad, "teleop")
    with pytest.raises(ValueError, match="3 finite numbers"):
        check_wrist_position((0.0, float("nan"), 0.2))
    clipped, moved = clip_wrist_position((0.0, 0.9, -0.3))
    assert moved and clipped.tolist() == [0.0, WORKSPACE_MAX[1], WORKSPACE_MIN[2]]
    assert WORKSPACE_MIN[2] > 0.0  # the palm stays above the table top (z = 0)


# -- files and folders ----------------------------------------------------------------------------
def test_a_file_given_as_the_recordings_folder_is_one_line(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, err = run_cli(capsys, "run", "--record", "--recordings", str(afile))
    assert code == 2 and "is not a folder" in one_line_error(err)
    code, err = run_cli(capsys, "run", "--record", "--recordings", str(afile / "sub"))
    assert code == 2 and "Not a directory" in one_line_error(err)
    assert afile.read_text() == "x"


def test_a_permission_error_is_one_line(tmp_path, capsys, monkeypatch):
    def refuse(self, *args, **kwargs):  # as for a user without rights (the tests run as root)
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "mkdir", refuse)
    code, err = run_cli(capsys, "run", "--record", "--recordings", str(tmp_path / "no"))
    line = one_line_error(err)
    assert code == 2 and line.endswith(f"{tmp_path / 'no'}: Permission denied")


def test_recording_files_are_only_created_directly_in_their_folder(tmp_path):
    from tacdexgrasp.recording.naming import _reserve

    for name in ("../x.rrd", "a/b.rrd", "/tmp/x.rrd", ".."):
        with pytest.raises(ValueError, match="must be a file name"):
            _reserve(tmp_path / "rec", name)
    assert not (tmp_path / "rec").exists() and not (tmp_path / "x.rrd").exists()


def _mesh_object(tmp_path: Path, mesh: str, size: float = 1.0) -> Path:
    path = tmp_path / "thing.toml"
    path.write_text(
        f'name = "thing"\ncategory = "rigid"\nshape = "mesh"\nsize = [{size}]\n'
        f'mass = 0.05\nfriction = 0.7\nmesh_path = "{mesh}"\n'
    )
    return path


def test_a_broken_or_oversized_mesh_object_is_one_line(tmp_path, capsys):
    import trimesh

    (tmp_path / "bad.obj").write_bytes(b"v 1 2\nf 1 2 3\n")  # trimesh raises inside
    code, err = run_cli(capsys, "run", "--object", str(_mesh_object(tmp_path, "bad.obj")))
    assert code == 2 and "trimesh cannot read" in one_line_error(err)
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(tmp_path / "cube.stl")
    code, err = run_cli(capsys, "run", "--object", str(_mesh_object(tmp_path, "cube.stl", 40.0)))
    line = one_line_error(err)  # 2 m across: the primitives' size range applies
    assert code == 2 and "object field 'size'" in line and "m, as for the other shapes" in line


def test_the_docs_custom_object_example_loads(tmp_path):
    """The object file of docs/usage.md, as written there (its `mesh_path` field included)."""
    import trimesh

    from tacdexgrasp.objects import load_object_file

    usage = (ROOT / "docs" / "usage.md").read_text()
    section = usage.split("## Custom objects", 1)[1]
    example = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    assert "mesh_path" in example
    mesh = re.search(r'mesh_path\s*=\s*"([^"]+)"', example).group(1)
    trimesh.creation.cylinder(radius=0.04, height=0.09).export(tmp_path / mesh)
    (tmp_path / "mug.toml").write_text(example)
    spec = load_object_file(tmp_path / "mug.toml")
    assert spec.mesh_path == str((tmp_path / mesh).resolve())
    as_mesh = re.sub(r'(?m)^shape = .*$', 'shape = "mesh"', example)
    as_mesh = re.sub(r"(?m)^size = .*$", "size = [1.0]", as_mesh)
    (tmp_path / "mesh.toml").write_text(as_mesh)
    np.testing.assert_allclose(load_object_file(tmp_path / "mesh.toml").extents,
                               (0.08, 0.08, 0.09), atol=1e-6)


# -- clean exits ----------------------------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import sys
    from app.cli import main
    from tacdexgrasp.recording.recorder import Recorder

    feed = Recorder.__call__

    def noisy(self, record):  # every tick the recorder was handed, for the test to compare
        feed(self, record)
        print("tick", record.tick, flush=True)

    Recorder.__call__ = noisy
    sys.exit(main(sys.argv[1:]))
    """
)


def test_sigterm_during_run_record_keeps_the_last_ticks_and_the_footer(tmp_path):
    folder = tmp_path / "rec"
    argv = ["run", "--record", "--recordings", str(folder), "--scenario", "lift_hold",
            "--rig", "ideal"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    last = None
    try:
        for line in proc.stdout:
            if line.startswith("tick"):
                last = int(line.split()[1])
                if last >= 60:
                    break
        assert last is not None and last >= 60, "the run ended before it could be stopped"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    ticks = [int(line.split()[1]) for line in out.splitlines() if line.startswith("tick")]
    last = max([last, *ticks])
    assert proc.returncode == 143, err
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err, err
    from tacdexgrasp.recording import read_recording

    (path,) = folder.glob("*.rrd")
    rec = read_recording(path)
    assert rec.complete, rec.problem  # Rerun's end marker and footer are there
    assert rec.outcome["status"] == "interrupted" and "SIGTERM" in rec.outcome["error"]
    # every tick handed to the recorder reached the file: each printed one, and at most one
    # more, handed to the recorder just before the signal cut its print (the child prints
    # after feeding)
    assert last <= rec.ticks[-1] <= last + 1, (rec.ticks[-1], last)
    assert list(rec.ticks) == list(range(rec.ticks[0], rec.ticks[-1] + 1))


def test_buffered_ticks_are_written_after_one_short_flush_interval(tmp_path, monkeypatch):
    """What a SIGKILL can lose: the ticks of at most one flush interval (FLUSH_INTERVAL of
    wall time), with the default settings the CLI uses."""
    from tacdexgrasp.episode import Episode, EpisodeConfig
    from tacdexgrasp.recording import recorder as module

    assert module.FLUSH_INTERVAL <= 0.25
    clock = [1000.0]
    monkeypatch.setattr(module.time, "monotonic", lambda: clock[0])
    recorder = module.Recorder.for_episode(EpisodeConfig(rig="ideal"), directory=tmp_path)
    episode = Episode(EpisodeConfig(rig="ideal"))
    try:
        for _ in range(5):
            recorder(episode.tick())
            clock[0] += 0.01
        assert recorder.ticks_written == 0  # buffered: the interval has not passed
        clock[0] += module.FLUSH_INTERVAL
        recorder(episode.tick())
        assert recorder.ticks_written == 6  # handed over to the file's writer
    finally:
        recorder.close()
