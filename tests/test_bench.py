"""Metrics on synthetic ticks (both F_max/G readings, both success thresholds) and the bench's
options: parsing, validation of bad names, and that one cell runs exactly one cell.

No physics runs here: the bench tests replace `run_job` with synthetic episodes.
"""

import json

import numpy as np
import pytest

from app.cli import build_parser, main
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import PAPER_ORDER
from tacdexgrasp.core.types import GRAVITY, WristState
from tacdexgrasp.evaluation import bench
from tacdexgrasp.evaluation import tables as bench_tables
from tacdexgrasp.objects import PAPER_OBJECTS, get_object
from tacdexgrasp.runtime.metrics import HAND_PARTS, PUBLIC_CRITERIA, MetricsTracker, SuccessCriteria
from tacdexgrasp.runtime.tick_record import TickRecord

TABLE_Z = 0.05  # [m] where the synthetic object rests before the lift


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _record(t, object_position, object_rotation, wrist_position, method, mass) -> TickRecord:
    z = np.zeros((4, 3))
    normals = np.tile([1.0, 0.0, 0.0], (4, 1))
    return TickRecord(
        time=t, tick=int(round(t * 30)), stage="transport", method=method, q=np.zeros(16),
        q_target=np.zeros(16), wrist_position=np.asarray(wrist_position, float),
        wrist_rotation=np.eye(3), wrist_target=np.asarray(wrist_position, float),
        object_position=np.asarray(object_position, float), object_rotation=object_rotation,
        in_contact=np.ones(4, bool), contact_points=z, normals=normals,
        measured_forces=normals * 0.5, target_forces=normals * 0.6, has_target=np.ones(4, bool),
        force_ratio=np.zeros(4), at_limit=np.zeros(4, bool), taxels=np.zeros((4, 2, 2, 3)),
        mu_est=0.45, mass_est=mass, gravity_est=np.zeros(3), mu_true=0.5, mass_true=mass,
    )


def synthetic_episode(forces, spec=None, method="tacdexgrasp", slip=0.0, rotation_deg=0.0,
                      pre_grasp=None, masses=None, criteria=None, rig="", rig_variation=None):
    """Run a MetricsTracker over a made-up episode and return its result.

    forces: per tick after the grasp starts, dicts of HAND_PARTS -> |force| [N]; the wrist
    lifts 10 cm over them while the object slips `slip` [m] and turns `rotation_deg` in the
    hand (linearly). pre_grasp: ticks before the grasp starts (ignored by the peaks).
    masses: the true mass [kg] per tick (mass steps), default the object's.
    """
    spec = spec or get_object("bottle")
    m = MetricsTracker(criteria or SuccessCriteria(), spec, rig=rig, rig_variation=rig_variation)
    wrist0 = np.array([0.0, 0.0, TABLE_Z + 0.1])
    obj0 = np.array([0.0, 0.0, TABLE_Z])
    t = 0.0
    for f in pre_grasp or []:
        m.update(_record(t, obj0, np.eye(3), wrist0, method, spec.mass), f, True, "approach")
        t += 1 / 30
    m.start_grasp(t)
    m.grasped((obj0, np.eye(3)), WristState(t, wrist0, np.eye(3)))
    m.start_transport(t)
    n = len(forces)
    for k, f in enumerate(forces):
        s = (k + 1) / n
        if masses is not None:
            m.mass_changed(masses[k])
        lift = np.array([0.0, 0.0, 0.10 * s])
        obj = obj0 + lift + np.array([slip * s, 0.0, 0.0])
        rec = _record(t, obj, _rot_z(rotation_deg * s), wrist0 + lift, method, m.mass_true)
        m.update(rec, f, False, "transport")
        if m.dropped:
            break
        t += 1 / 30
    m.end_transport(t)
    return m.result()


def _random_forces(rng, n, palm=0.0):
    return [dict(zip(HAND_PARTS, [*rng.uniform(0.0, 3.0, 4), palm], strict=True))
            for _ in range(n)]


def _parts(thumb=0.0, index=0.0, middle=0.0, ring=0.0, palm=0.0):
    return {"thumb": thumb, "index": index, "middle": middle, "ring": ring, "palm": palm}


# -- the two readings of F_max/G ------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_force_readings_bound_each_other_and_match_their_definitions(seed):
    rng = np.random.default_rng(seed)
    forces = _random_forces(rng, 60)
    # some ticks with a single finger or none at all
    forces[5] = _parts(thumb=4.0)
    forces[6] = _parts()
    res = synthetic_episode(forces)
    weight = get_object("bottle").mass * GRAVITY
    sums = [sum(f.values()) for f in forces]
    singles = [max(f[p] for p in HAND_PARTS[:4]) for f in forces]
    assert res.f_max_over_g == pytest.approx(max(sums) / weight)
    assert res.f_peak_contact_over_g == pytest.approx(max(singles) / weight)
    assert res.f_peak_contact_over_g <= res.f_max_over_g <= 4 * res.f_peak_contact_over_g
    assert res.traces["part_forces"].shape == (60, len(HAND_PARTS))
    assert res.traces["total_force"] == pytest.approx(sums)
    assert res.traces["parts"] == list(HAND_PARTS)


def test_the_bounds_are_tight():
    one_finger = synthetic_episode([_parts(index=3.0)] * 10)
    assert one_finger.f_max_over_g == pytest.approx(one_finger.f_peak_contact_over_g)
    four_equal = synthetic_episode([_parts(2.0, 2.0, 2.0, 2.0)] * 10)
    assert four_equal.f_max_over_g == pytest.approx(4 * four_equal.f_peak_contact_over_g)


def test_the_palm_counts_in_the_sum_but_is_not_a_finger():
    res = synthetic_episode([_parts(1.0, 1.0, 1.0, 1.0, palm=6.0)] * 10)
    weight = get_object("bottle").mass * GRAVITY
    assert res.f_max_over_g == pytest.approx(10.0 / weight)
    assert res.f_peak_contact_over_g == pytest.approx(1.0 / weight)
    # a loaded palm is the one way past the upper bound (see the metrics module doc)
    assert res.f_max_over_g > 4 * res.f_peak_contact_over_g


def test_peaks_start_with_the_grasp_and_use_the_weight_at_each_tick():
    big = _parts(thumb=50.0, index=50.0)
    res = synthetic_episode([_parts(thumb=1.0)] * 4, pre_grasp=[big] * 3)
    weight = get_object("bottle").mass * GRAVITY
    assert res.f_max_over_g == pytest.approx(1.0 / weight)
    # the same force reads lower once the object is heavier
    spec = get_object("cup")
    res = synthetic_episode([_parts(thumb=1.0), _parts(thumb=2.0)], spec=spec,
                            masses=[spec.mass, 4 * spec.mass])
    assert res.f_peak_contact_over_g == pytest.approx(1.0 / (spec.mass * GRAVITY))


@pytest.mark.parametrize("bad, match", [
    ({"thumb": 1.0, "index": 1.0, "middle": 1.0, "ring": 1.0}, "palm"),
    (_parts(thumb=-1.0), "thumb"),
    (_parts(ring=float("nan")), "ring"),
])
def test_bad_finger_forces_name_the_part(bad, match):
    m = MetricsTracker(SuccessCriteria(), get_object("apple"))
    rec = _record(0.0, np.zeros(3), np.eye(3), np.zeros(3), "cop", 0.1)
    with pytest.raises(ValueError, match=match):
        m.update(rec, bad, False, "closing")


# -- success under ours and the public thresholds --------------------------------------------
@pytest.mark.parametrize("slip, rotation, ours, public", [
    (0.002, 2.0, True, True),
    (0.02, 0.0, False, True),  # 2 cm: over our 1 cm, under the public 5 cm
    (0.04, 0.0, False, True),  # past our 3 cm drop distance: not a drop for the public reading
    (0.0, 12.0, False, True),  # 12 deg: over our 10, under the public 15
    (0.0, 20.0, False, False),
    (0.08, 0.0, False, False),  # a drop
])
def test_success_under_both_thresholds(slip, rotation, ours, public):
    res = synthetic_episode([_parts(1.0, 1.0, 1.0, 1.0)] * 30, slip=slip, rotation_deg=rotation)
    assert res.success is ours, res.failure_reason
    assert res.success_public is public, res.failure_reason_public
    assert bool(res.failure_reason) is not ours
    assert bool(res.failure_reason_public) is not public
    assert res.criteria_public["max_slip"] == PUBLIC_CRITERIA.max_slip == 0.05
    assert res.criteria_public["max_rotation_deg"] == PUBLIC_CRITERIA.max_rotation_deg == 15.0
    if slip > PUBLIC_CRITERIA.drop_distance:
        assert res.failure_reason.startswith("dropped")


def test_summary_is_json_with_both_readings_and_the_rig():
    variation = {"servo_gain": np.float64(1.03), "zero_offsets": np.zeros(3)}
    res = synthetic_episode([_parts(1.0, 2.0)] * 5, rig="realistic", rig_variation=variation)
    summary = json.loads(json.dumps(res.summary()))
    for key in ("f_max_over_g", "f_peak_contact_over_g", "success", "success_public",
                "failure_reason_public", "criteria_public"):
        assert key in summary
    assert "traces" not in summary
    assert summary["rig"] == "realistic"
    assert summary["rig_variation"] == {"servo_gain": 1.03, "zero_offsets": [0.0, 0.0, 0.0]}


# -- bench options -----------------------------------------------------------------------------
def test_bench_defaults_are_the_papers_table():
    args = build_parser().parse_args(["bench"])
    assert args.objects is None  # the paper's 12 (the rigid ones with --faults)
    assert args.methods == ["robust", *PAPER_ORDER]  # the improved method first
    assert args.scenarios == ["transport"]
    assert args.rig == "realistic" and args.params is None and args.seeds is None  # 5
    objects = list(PAPER_OBJECTS)
    sel = bench.select(objects, args.methods, args.scenarios, 5, args.rig)
    assert sel.is_paper and list(sel.objects) == list(PAPER_OBJECTS)
    for command in (["run"], ["console"]):
        assert build_parser().parse_args(command).rig == "realistic"


def test_select_takes_lists_commas_and_object_files(tmp_path):
    mug = tmp_path / "mug.toml"
    mug.write_text('name = "mug"\ncategory = "rigid"\nshape = "cylinder"\nsize = [0.04, 0.09]\n'
                   'mass = 0.15\nfriction = 0.7\n')
    sel = bench.select(["bottle,apple", "bottle", str(mug)], "bodex, cop", ["lift_hold"], 2,
                       "ideal")
    assert sel.objects == {"bottle": "bottle", "apple": "apple", "mug": str(mug.resolve())}
    assert sel.methods == ("bodex", "cop") and sel.scenarios == ("lift_hold",)
    assert not sel.is_paper and sel.params is None and sel.params_label == "default"


@pytest.fixture
def no_episodes(monkeypatch):
    def refuse(job):
        raise AssertionError(f"an episode ran: {job}")

    monkeypatch.setattr(bench, "run_job", refuse)
    monkeypatch.setattr(bench, "run_group", lambda jobs: [refuse(j) for j in jobs])


@pytest.mark.parametrize("argv, field, valid", [
    (["--objects", "bottle", "teapot"], "--objects", "heavy_bottle"),
    (["--methods", "tacdexgrasp,pid"], "--methods", "no-socp"),
    (["--scenarios", "juggle"], "--scenarios", "lift_hold"),
    (["--rig", "perfect"], "--rig", "realistic, ideal"),
    (["--seeds", "0"], "--seeds", ">= 1"),
])
def test_bad_bench_choices_give_one_line_listing_the_valid_ones(argv, field, valid, capsys,
                                                                 tmp_path, no_episodes):
    code = main(["bench", "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"tacdexgrasp bench: error: {field}:")
    assert valid in err
    assert not (tmp_path / "out").exists()


def test_bad_presets_give_one_line(capsys, tmp_path, no_episodes):
    assert main(["bench", "--params", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--params" in err and "not found" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"kp": 0.1, "kq": 2}')
    assert main(["bench", "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "kq" in err and "valid" in err


@pytest.mark.parametrize("command", ["run", "console"])
def test_run_and_console_check_the_rig(command, capsys):
    assert main([command, "--rig", "perfect"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rig" in err and "realistic, ideal" in err


def _fake_episodes(monkeypatch, calls) -> None:
    """Bench episodes replaced by synthetic ones (run alone or in a shared-approach group)."""
    run = _fake_run_job(calls)
    monkeypatch.setattr(bench, "run_job", run)
    monkeypatch.setattr(bench, "run_group", lambda jobs: [run(j) for j in jobs])


def _fake_run_job(calls):
    def run(job):
        calls.append(job)
        rng = np.random.default_rng(job.seed)
        return synthetic_episode(_random_forces(rng, 20), spec=get_object(job.object),
                                 method=job.method, slip=0.003 * job.seed, rig=job.rig)

    return run


def test_one_cell_runs_exactly_one_episode(monkeypatch, tmp_path, capsys):
    calls = []
    _fake_episodes(monkeypatch, calls)
    preset = ControllerParams().save(tmp_path / "preset.json")
    out = tmp_path / "out"
    code = main(["bench", "--objects", "bottle", "--methods", "tacdexgrasp", "--seeds", "1",
                 "--rig", "ideal", "--params", str(preset), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    params = ControllerParams.load(preset)
    assert calls == [bench.Job("bottle", "tacdexgrasp", 0, "transport", None, "ideal", params)]
    assert calls[0].params is not None  # the preset, not "the defaults"
    summary = json.loads(captured.out)  # with --json, stdout is only the summary
    assert summary["episodes"] == 1 and summary["rig"] == "ideal"
    assert summary["params"] == str(preset) and summary["objects"] == ["bottle"]
    tables = (out / "tables.md").read_text()
    assert tables.startswith("# Bench on the ideal rig")
    assert "F_max/G (F_peak/G) [F_max/floor] / success (public success)" in tables
    assert "| Elongated |" in tables and "| Rigid |" not in tables  # only what ran
    assert "F_peak/G" in tables and "Public (#/K)" in tables
    t1 = (out / "table1.csv").read_text().splitlines()
    assert t1[0] == ",".join(bench_tables.TABLE_ONE_CSV_HEAD)
    assert len(t1) == 3  # elongated and total
    t2 = (out / "table2.csv").read_text().splitlines()
    assert t2[0] == ",".join(bench_tables.TABLE_TWO_CSV_HEAD)
    assert t2[1].startswith("transport,tacdex")
    episodes = (out / "episodes.csv").read_text().splitlines()
    assert len(episodes) == 2 and "f_peak_contact_over_g" in episodes[0]
    (line,) = (out / "episodes.jsonl").read_text().splitlines()
    row = json.loads(line)
    assert row["object"] == "bottle" and row["rig"] == "ideal" and "success_public" in row
    assert [p.rsplit("/", 1)[-1] for p in summary["plots"]] == ["force_tracking.png"]


def test_the_full_table_runs_every_cell_and_the_robustness_extras(monkeypatch, tmp_path, capsys):
    calls = []
    _fake_episodes(monkeypatch, calls)
    summary = bench.run_bench(tmp_path, seeds=1, workers=1, progress=False)
    assert summary["episodes"] == len(calls) == 6 * 12 + 2  # six methods, plus cup and shake
    transport = [(j.object, j.method) for j in calls if j.scenario == "transport"]
    assert sorted(transport) == sorted(
        (o, m) for o in PAPER_OBJECTS for m in ("robust", *PAPER_ORDER)
    )
    extras = [(j.object, j.method, j.scenario) for j in calls if j.scenario != "transport"]
    assert sorted(extras) == [("bottle", "robust", "shake"), ("cup", "robust", "mass_steps")]
    assert all(j.rig == "realistic" and j.params is None for j in calls)
    tables = (tmp_path / "tables.md").read_text()
    for title in ("| COP |", "| BODex |", "| w/o PID |", "| w/o SOCP |", "| TacDexGrasp |"):
        assert title in tables
    for row in ("| Rigid |", "| Deformable |", "| Elongated |", "| Total |"):
        assert row in tables
    # Table II for the improved (default) method and the paper's
    assert "## Table II: TacDexGrasp-R (improved) per object" in tables
    assert "## Table II: TacDexGrasp per object" in tables
    assert len(summary["plots"]) == 3
    assert "Rig: realistic" in capsys.readouterr().out
