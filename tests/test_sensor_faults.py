"""Sensor faults are seen, reported and handled (issue 12, part 2): the sensor health block on
synthetic frames, the solver fallback, and short episodes with faults injected on the ideal
rig (lift and hold a white box from a grasp file)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from tacdexgrasp.control.registry import DEFAULT_METHOD
from tacdexgrasp.control.sensor_health import SensorHealth, SensorHealthParams
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.episode import EpisodeConfig, Stage
from tacdexgrasp.evaluation.fault_bench import expand_faults, run_fault_bench
from tacdexgrasp.evaluation.faults import FaultSpec, faulty_episode, run_with_faults
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS
from tacdexgrasp.planning.grasp_file import load_grasp

GRASP = Path(__file__).parent / "data" / "backends_white_box_grasp.json"
XY = np.stack(np.meshgrid(np.arange(10) * 1e-3, np.arange(10) * 1e-3, indexing="ij"), axis=-1)
CLOSING = np.zeros(16)
for _f in FINGERS:
    CLOSING[list(FINGER_JOINTS[_f])[1:]] = 1.0


class Pads:
    """Synthetic frames at 30 Hz: each pad with noise of `noise` [N] per taxel and a press of
    `press` [N] (0: not touching)."""

    def __init__(self, noise=1e-3, press=0.8, seed=0):
        self.rng = np.random.default_rng(seed)
        self.noise, self.press = noise, dict.fromkeys(FINGERS, press)
        self.k = 0

    def reading(self, finger, noise=None):
        taxels = self.rng.normal(0.0, self.noise if noise is None else noise, (10, 10, 3))
        taxels[4:6, 4:6, 2] -= self.press[finger] / 4
        return PadReading(finger, taxels, XY, np.array([0.0, 0.0, 1.0]))

    def frame(self, **changes):
        """The next frame; changes: finger -> a PadReading, or None to leave the pad out."""
        self.k += 1
        pads = {f: self.reading(f) for f in FINGERS}
        for finger, reading in changes.items():
            if reading is None:
                pads.pop(finger)
            else:
                pads[finger] = reading
        return TactileFrame(self.k / 30, self.k, pads)


def feed(health, pads, n, **changes):
    """Check n frames as they arrive (1 ms old); the last check."""
    for _ in range(n):
        frame = pads.frame(**{f: (c(pads) if callable(c) else c) for f, c in changes.items()})
        check = health.check(frame, frame.stamp + 1e-3)
    return check


def kinds(health):
    return {(f.kind, f.finger) for f in health.faults}


# -- the sensor health block -----------------------------------------------------------------
def test_a_pad_that_reads_exactly_zero_is_dead_and_taken_out():
    health, pads = SensorHealth(), Pads()
    assert feed(health, pads, 25).good and not health.faults  # the floor is measured
    zero = PadReading("index", np.zeros((10, 10, 3)), XY)
    check = feed(health, pads, 2, index=zero)  # not yet found: bridged, never read as 0 N
    assert not health.faults and check.usable.pads["index"].normal_force > 0.7
    check = feed(health, pads, 4, index=zero)
    assert ("dead_pad", "index") in kinds(health)
    assert "index" in check.faulty and check.good
    assert any("index: dead pad" in text for text in check.active)
    # its last reading in contact stands in for it (the finger holds its command)
    assert check.usable.pads["index"].normal_force == pytest.approx(0.8, abs=0.05)
    assert health.faulty["index"].kind == "dead_pad"


def test_a_pad_that_reads_nothing_while_its_finger_presses_is_dead():
    health, pads = SensorHealth(), Pads()
    feed(health, pads, 25)
    q = np.full(16, 0.5)
    command = q + 0.05 * CLOSING  # about 0.15 rad beyond q on each finger: pressing hard
    limp = lambda p: p.reading("middle", noise=1e-3)  # noisy but no force  # noqa: E731
    pads.press["middle"] = 0.0
    for engaged, moving in ((False, False), (True, True)):
        health_quiet = SensorHealth()
        feed(health_quiet, Pads(), 25)
        for _ in range(8):
            frame = pads.frame(middle=limp(pads))
            dq = np.full(16, 0.5 if moving else 0.0)
            health_quiet.check(frame, frame.stamp, q, dq, command, CLOSING, FINGERS, engaged)
        assert not health_quiet.faults, (engaged, moving)  # free, or still closing: no fault
    for _ in range(6):
        frame = pads.frame(middle=limp(pads))
        check = health.check(frame, frame.stamp, q, np.zeros(16), command, CLOSING, FINGERS, True)
    assert ("dead_pad", "middle") in kinds(health) and "middle" in check.faulty
    assert "while its joints press" in health.faulty["middle"].detail


def test_a_finger_resting_short_of_its_targets_in_free_space_is_not_a_dead_pad():
    """Gear friction stops a free joint a little short of its target (friction over the P
    gain, about 0.011-0.015 rad on the real servos): three joints 0.024 rad short sum past
    dead_deflection (0.072 > 0.06 rad), but that is the servos' lag, not a press."""
    health, pads = SensorHealth(), Pads()
    feed(health, pads, 25)
    q = np.full(16, 0.5)
    pads.press["middle"] = 0.0
    for lag, dead in ((0.024, False), (0.06, True)):
        health = SensorHealth()
        feed(health, Pads(), 25)
        for _ in range(8):
            frame = pads.frame(middle=pads.reading("middle"))
            health.check(frame, frame.stamp, q, np.zeros(16), q + lag * CLOSING, CLOSING,
                         FINGERS, True)
        assert (("dead_pad", "middle") in kinds(health)) is dead, lag


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_pad_is_taken_out_at_once(bad):
    health, pads = SensorHealth(), Pads()
    feed(health, pads, 3)
    reading = pads.reading("thumb")
    reading.taxel_forces[0, 0, 0] = bad
    check = feed(health, pads, 1, thumb=reading)
    assert ("non_finite", "thumb") in kinds(health)
    usable = check.usable.pads["thumb"]  # the stand-in: its last finite reading
    assert np.all(np.isfinite(usable.taxel_forces))


def test_a_dropped_pad_is_bridged_then_taken_out():
    health, pads = SensorHealth(), Pads()
    feed(health, pads, 3)
    check = feed(health, pads, 1, ring=None)
    assert "ring" in check.usable.pads and not health.faults  # one frame: bridged
    feed(health, pads, 2)
    check = feed(health, pads, 3, ring=None)
    assert ("dropout", "ring") in kinds(health) and "ring" in check.faulty


def test_noise_far_above_the_floor_is_found_and_the_floor_is_not():
    health, pads = SensorHealth(), Pads(noise=2e-4)
    assert not feed(health, pads, 60).faulty  # its own floor, in contact: no fault
    pads.noise = 1e-3  # five times the floor
    check = feed(health, pads, 20)
    assert {("noise", f) for f in FINGERS} <= kinds(health)
    assert not check.good  # every pad out of use: no good frame


def test_stale_frames_are_never_given_to_the_controller():
    health, pads = SensorHealth(), Pads()
    frame = pads.frame()
    assert health.check(frame, frame.stamp + 0.01).usable is not None
    old = health.check(frame, frame.stamp + 0.5)  # the same frame, half a second later
    assert old.usable is None and "0.50 s old" in old.stale
    newer, older = pads.frame(), None
    health.check(newer, newer.stamp)
    older = TactileFrame(newer.stamp - 0.1, newer.sequence + 1, newer.pads)  # out of order
    assert health.check(older, newer.stamp + 0.01).usable is None
    assert health.check(None, newer.stamp + 0.5).stale == "no tactile frame"
    assert ("stale_frame", "") in kinds(health)


def test_late_frames_are_reported_but_used():
    health, pads = SensorHealth(), Pads()
    for _ in range(12):
        frame = pads.frame()
        check = health.check(frame, frame.stamp + 0.1)  # 100 ms old
    assert check.good and check.usable is not None and ("latency", "") in kinds(health)


def test_health_parameters_are_checked():
    with pytest.raises(ValueError, match="max_frame_age"):
        SensorHealthParams(max_frame_age=-1.0)
    with pytest.raises(ValueError, match="stand_in"):
        SensorHealthParams(stand_in=1)


# -- the solver fallback ---------------------------------------------------------------------
def test_an_exception_in_the_allocator_is_held_not_raised():
    from test_methods import frame as method_frame
    from test_methods import observe, started

    method = started("tacdexgrasp")
    good = method.transport_step(observe(method_frame(1)))

    def broken(obs, estimate, dt):
        raise ZeroDivisionError("inside the solver")

    method.allocator.allocate = broken
    report = method.transport_step(observe(method_frame(2)))
    assert report.held and report.solver_status == "error"
    assert "ZeroDivisionError" in report.note
    assert set(report.target_forces) == set(good.target_forces)
    assert np.all(np.isfinite(report.q_target))


# -- episodes with faults --------------------------------------------------------------------
def _config(**changes):
    options = dict(object="white_box", method=DEFAULT_METHOD, scenario="lift_hold", rig="ideal",
                   external_grasp=load_grasp(GRASP))
    return EpisodeConfig(**{**options, **changes})


def _run(*faults, onset=1.0):
    records = []
    specs = [FaultSpec.parse(f, onset) for f in faults]
    result, report = run_with_faults(_config(), specs, on_tick=records.append)
    return result, report, records


def test_with_a_dead_pad_the_object_is_held_and_the_fault_reported():
    """(With the friction press on, off by default, this one episode slips out at the end
    of the hold, 14.9 s, while over the 32 dead and NaN pad faults of the four rigid objects
    at this onset, seed 0, realistic rig, the press holds 26 against 23 without it.)"""
    result, report, records = _run("dead_pad:index")
    assert result.success, result.failure_reason
    assert report["reported"] == {"dead_pad:index": True}
    assert [f["kind"] for f in result.faults] == ["dead_pad"] and report["nonfinite_commands"] == 0
    found = next(r for r in records if r.faults)
    assert "index: dead pad" in found.faults[0]
    # from then on the index finger holds the command it had: it neither closes nor opens
    idx = list(FINGER_JOINTS["index"])
    later = [r.q_target[idx] for r in records if r.time > found.time + 0.1]
    assert np.ptp(np.array(later), axis=0).max() < 1e-9
    assert records[-1].faults == found.faults


def test_with_every_frame_lost_the_object_is_set_down_not_dropped():
    result, report, records = _run("no_frames")
    assert result.set_down and not result.success
    assert result.failure_reason.startswith("set down after no good tactile frame")
    assert {f["kind"] for f in result.faults} == {"stale_frame", "set_down"}
    assert report["reported"] == {"no_frames": True} and report["nonfinite_commands"] == 0
    stale = [r for r in records if any("stale frame" in t for t in r.faults)]
    assert stale and all(r.stage in ("transport", "setdown", "failed") for r in stale)
    # never acted on: the joint command holds from the first stale frame until it opens
    holding = [r.q_target for r in stale if r.stage == "transport"]
    assert np.ptp(np.array(holding), axis=0).max() < 1e-9
    stages = [r.stage for r in records]
    assert "setdown" in stages and stages[-1] == "failed"
    down = next(r for r in records if r.stage == "setdown")
    assert down.object_position[2] > records[0].object_position[2] + 0.005  # it was up
    assert abs(records[-1].object_position[2] - records[0].object_position[2]) < 0.005


def test_a_nan_pad_never_reaches_the_servos():
    result, report, _ = _run("nan_pad:thumb", "dropout50:ring", onset=0.5)
    assert report["nonfinite_commands"] == 0 and report["commands"] > 100
    assert report["reported"] == {"nan_pad:thumb": True, "dropout50:ring": True}
    assert result.success or result.set_down, result.failure_reason  # never dropped


def test_noise_is_reported_and_the_object_is_not_dropped():
    result, report, _ = _run("noise5x")
    assert report["reported"] == {"noise5x": True}
    assert result.success or result.set_down, result.failure_reason


def test_a_solver_failing_through_the_transport_sets_the_object_down():
    result, report, records = _run("solver_failure")
    assert report["reported"] == {"solver_failure": True}
    assert result.set_down, result.failure_reason
    assert "allocator failed" in result.failure_reason
    assert any("allocator: InjectedSolverFailure" in r.note for r in records)


def test_the_estop_wins_over_a_set_down():
    episode, tick = faulty_episode(_config(), [FaultSpec("no_frames", onset=0.5)])
    episode.rig.wait(0.3)
    episode.grasp()
    while episode.stage != Stage.SETDOWN and episode.time < 15:
        if episode.stage == Stage.GRASPED:
            episode.transport()
        tick(episode.tick())
    assert episode.stage == Stage.SETDOWN and not episode.can("wrist")
    episode.estop()
    tick(episode.tick())
    assert episode.stage == Stage.ESTOP


def test_run_with_faults_lists_them_in_the_json(capsys):
    code = main([
        "run", "--scenario", "lift_hold", "--rig", "ideal", "--grasp", str(GRASP),
        "--fault", "dropout100:ring", "--fault", "latency3x", "--fault-onset", "1", "--json",
    ])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    found = {(f["kind"], f["finger"]) for f in out["faults"]}
    assert {("dropout", "ring"), ("latency", "")} <= found and out["set_down"] is False


def test_bad_fault_names_are_one_line_errors(capsys):
    assert main(["run", "--fault", "dead_pad:pinky"]) == 2
    assert "valid: thumb, index, middle, ring" in capsys.readouterr().err
    assert main(["run", "--fault", "noise5x:index"]) == 2
    assert main(["run", "--fault", "melt"]) == 2
    assert expand_faults(["dead_pad"]) == ["none"] + [f"dead_pad:{f}" for f in FINGERS]


def test_the_fault_bench_reports_each_fault(tmp_path):
    summary = run_fault_bench(
        tmp_path, faults=["nan_pad:thumb"], objects=["white_box"], rig="ideal", workers=1,
        onset=1.0, progress=False,
    )
    assert summary["episodes"] == 2 and summary["nonfinite_commands"] == 0
    text = (tmp_path / "faults.md").read_text()
    assert "| nan_pad:thumb | 1 |" in text and "non_finite 1/1" in text
    rows = [json.loads(line) for line in (tmp_path / "fault_episodes.jsonl").open()]
    assert [r["fault"] for r in rows] == ["none", "nan_pad:thumb"] and rows[1]["reported"]
