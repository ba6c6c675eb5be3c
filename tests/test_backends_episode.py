"""An Episode holds an object on the emulated real rig: the MuJoCo rig steps in real time
behind a Dynamixel bus on a pseudo-terminal (driven by dynamixel-sdk), Tac3D frames on the
loopback and a UR stand-in, and the Episode sees only the HardwareRig built on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tacdexgrasp.backends.hardware_rig import build_hardware_rig
from tacdexgrasp.backends.rig_config import Mount
from tacdexgrasp.emulators.emulated_rig import EmulatedRig
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage
from tacdexgrasp.planning.grasp_file import load_grasp

pytest.importorskip("dynamixel_sdk")

GRASP = Path(__file__).parent / "data" / "backends_white_box_grasp.json"
"""The white box's grasp on the ideal rig (seed 0), as tacdexgrasp.runtime.prediction planned it and
planning.grasp_file.save_grasp wrote it: the real rig has no camera."""

MOUNTS = {
    "thumb": Mount((0.0, 0.0, 0.0), (np.pi, 0.0, 0.0)),
    "index": Mount((0.0005, 0.0, 0.0), (0.0, 0.0, np.pi / 2)),
}
"""Sensors mounted turned on their pads: the rig config's mounts must undo it."""

OFFSETS = np.linspace(-0.03, 0.03, 16)
"""Motor offsets [rad] of the emulated hand, known to the rig config."""


def test_an_episode_holds_an_object_on_the_emulated_real_rig():
    with EmulatedRig("white_box", mounts=MOUNTS, offsets=OFFSETS) as emulated:
        config = emulated.rig_config(read_rate_hz=50)
        rig = build_hardware_rig(config, arm=(emulated.arm, emulated.arm), clock=emulated.clock)
        try:
            config = EpisodeConfig(
                object="white_box", scenario="lift_hold", external_grasp=load_grasp(GRASP)
            )
            episode = Episode(config, rig=rig)
            assert episode.truth is None and episode.stage == Stage.PREDICTED
            z0 = emulated.object_position[2]
            rig.wait(0.3)
            episode.grasp()
            while episode.stage in (Stage.APPROACH, Stage.CLOSING) and rig.time < 12.0:
                episode.tick()
            assert episode.stage == Stage.GRASPED, episode.failure
            episode.transport()
            t0 = rig.time
            while rig.time - t0 < 3.0:
                record = episode.tick()
            assert episode.stage == Stage.TRANSPORT, episode.failure
            # the simulator, unseen by the Episode, has the object up in the hand
            assert emulated.object_position[2] - z0 > 0.015
            assert not emulated.touches_table
            assert sum(emulated.finger_forces[f] for f in ("thumb", "index", "middle")) > 0.5
            assert record.in_contact.sum() >= 2 and np.all(np.isnan(record.object_position))
            rates = rig.rates()
            # measured on the rig's clock (the simulation's): about 30 tactile frames a second
            assert min(rates["tactile_hz"].values()) > 20 and rates["hand"]["command_hz"] > 10
            assert rates["hand"]["read_hz"] > 10 and rates["arm"]["servo_hz"] > 10
            assert rig.fault is None
        finally:
            rig.close()


def test_run_holds_an_object_on_the_emulated_real_rig(tmp_path, monkeypatch, capsys):
    """`tacdexgrasp run --rig-config rig.toml --grasp grasp.json`: the rig from the factory
    (here given the UR stand-in and the simulation's clock), the Episode on it, the rig
    closed at the end."""
    import json

    from app.cli import main
    from tacdexgrasp.backends.rig_config import dump_rig_config
    from tacdexgrasp.runtime import rigs

    with EmulatedRig("white_box", mounts=MOUNTS, offsets=OFFSETS) as emulated:
        path = tmp_path / "rig.toml"
        path.write_text(dump_rig_config(emulated.rig_config(read_rate_hz=50, watchdog_s=1.0)))
        built = []

        def build(config_path):
            rig = build_hardware_rig(
                config_path, arm=(emulated.arm, emulated.arm), clock=emulated.clock
            )
            built.append(rig)
            return rig

        monkeypatch.setattr(rigs, "build_rig_from_config", build)
        z0 = emulated.object_position[2]
        code = main(["run", "--rig-config", str(path), "--grasp", str(GRASP), "--scenario",
                     "lift_hold", "--json"])
        lifted = emulated.object_position[2] - z0
        captured = capsys.readouterr()
    assert code == 0 and len(built) == 1, captured.err
    out = json.loads(captured.out)
    assert lifted > 0.05, (out["failure_reason"], out["faults"])
    assert out["faults"] == [] and out["object"] == "white_box"
    assert built[0].hand._thread is None  # closed: the bus thread has stopped
