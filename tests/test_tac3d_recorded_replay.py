"""tools/tac3d_recorded_replay.py on a recording in the Tac3D SDK's layout (written here with
random values in the ranges of real frames): every frame is decoded bit for bit although
hostile datagrams come between and inside them, and the receiver lives."""

from __future__ import annotations

import numpy as np

from tools.tac3d_recorded_replay import main, replay, sensor_folders


def _recording(folder, frames: int = 24, points: int = 400, seed: int = 3) -> None:
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    scale = {"3D_Positions": 11.0, "3D_Normals": 1.0, "3D_Displacements": 1.5,
             "3D_Forces": 0.3, "3D_ResultantForce": 8.0, "3D_ResultantMoment": 25.0}
    for name, s in scale.items():
        rows = 1 if name.startswith("3D_Resultant") else points
        np.save(folder / f"{name}.npy", rng.uniform(-s, s, (frames, rows, 3)))
    np.save(folder / "index.npy", np.arange(1811, 1811 + frames))
    np.save(folder / "sendTimestamp.npy", 68.0 + np.arange(frames) / 30.0)


def test_a_recorded_sensor_is_decoded_whole_through_garbage(tmp_path):
    _recording(tmp_path / "example" / "AD2-0065L")
    (folder,) = sensor_folders([tmp_path])
    result = replay(folder, seed=1)
    assert result["receiver_alive"]
    assert result["decoded_equal"] == result["frames"] == 24
    dropped = result["dropped"]
    assert dropped["oversized"] >= 24 and dropped["incomplete"] > 0  # the garbage was seen
    assert dropped["error"] == 0 and dropped["bad"] == 0


def test_the_tool_says_when_it_finds_no_recording(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "no recording found" in capsys.readouterr().err
