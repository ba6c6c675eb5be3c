"""Algorithm 1 end to end on the simulated rig: stages, metrics, methods, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tacdexgrasp.control.registry import METHODS
from tacdexgrasp.episode import Episode, EpisodeConfig, Stage, StageError
from tacdexgrasp.objects import ObjectSpec

pytestmark = pytest.mark.xdist_group("episode")  # module fixtures, tests in order


@pytest.fixture(scope="module")
def box_run():
    ep = Episode(EpisodeConfig(object="white_box", scenario="lift_hold"))
    records = []
    result = ep.run(on_tick=records.append)
    return ep, records, result


def test_tacdexgrasp_lifts_and_holds_a_box(box_run):
    ep, records, result = box_run
    stages = [r.stage for r in records]
    for stage in ("approach", "closing", "grasped", "transport", "done"):
        assert stage in stages
    assert result.success, result.failure_reason
    assert result.lifted and result.max_slip < 0.01
    # the estimates converge on the truth once the object is held
    assert 0.8 < result.g_est_over_g < 1.2
    assert result.mu_est_over_mu <= 1.2
    # targets never exceed the hand's limit, and what is commanded is always finite
    fn_target = np.array([np.einsum("ij,ij->i", r.target_forces, r.normals) for r in records])
    assert fn_target.max() <= ep.config.params.allocator.gamma_up + 1e-6
    assert all(np.all(np.isfinite(r.q_target)) for r in records)
    q_t = np.array([r.q_target for r in records])
    assert np.all(q_t >= ep.rig.hand.lower - 1e-9) and np.all(q_t <= ep.rig.hand.upper + 1e-9)


def test_force_metric_is_the_peak_of_summed_contact_forces(box_run):
    _, _, result = box_run
    tr = result.traces
    weight = result.mass * 9.81
    assert result.f_max_over_g == pytest.approx(tr["total_force"].max() / weight, rel=1e-6)
    assert result.f_max_over_g >= 1.0  # the grasp must at least carry the weight


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_an_episode(method):
    ep = Episode(EpisodeConfig(object="tissue", method=method, scenario="lift_hold"))
    result = ep.run()
    summary = result.summary()
    for key in ("success", "f_max_over_g", "g_est_over_g", "mu_est_over_mu", "failure_reason"):
        assert key in summary
    assert result.method == method
    assert result.f_max_over_g > 0
    assert result.success or result.failure_reason


@pytest.mark.parametrize("method", ["tacdexgrasp", "robust"])
def test_mass_steps_raise_the_weight_estimate_and_the_targets(method):
    ep = Episode(EpisodeConfig(object="cup", scenario="mass_steps", method=method))
    records = []
    result = ep.run(on_tick=records.append)
    tr = result.traces
    # 60 g of rice on the cup's true mass (which the realistic rig varies per episode)
    assert tr["mass_true"][-1] == pytest.approx(tr["mass_true"][0] + 0.06, abs=1e-6)
    held = np.array(tr["stage"]) == "transport"
    t = tr["time"][held]
    lifted = t[0] + ep.scenario.lift_time
    before_rice = (t > lifted + 0.5) & (t < lifted + 1.4)  # the first 30 g come at 1.5 s
    mass = tr["mass_est"][held]
    # a 10 g cup reads as the 20 g floor (the paper's initial estimate, also a lower bound)
    floor = ep.config.params.estimator.mass_init
    assert mass[before_rice].mean() == pytest.approx(floor, abs=0.004)
    assert mass[-10:].mean() == pytest.approx(0.070, abs=0.01)  # both steps were detected
    # the targets' net upward force carries the added weight (the SOCP balances G~), and the
    # summed normal targets rise with it (against the grip just before the rice: the improved
    # method relaxes its initial grip); the squeeze of four fingers on a 10 g cup is most of
    # the normal force, so the normal targets rise by less than the weight does
    stages = [r.stage for r in records]
    lift = np.array([r.target_forces[:, 2].sum() for r in records])[np.array(stages) == "transport"]
    assert len(lift) == len(t)
    added = 0.06 * 9.81  # [N]
    assert lift[-10:].mean() - lift[before_rice][-3:].mean() > 0.6 * added
    target = tr["target_normal"][held].sum(axis=1)
    assert target[-10:].mean() > target[before_rice][-3:].mean() + 0.1


def test_stage_actions_are_checked():
    ep = Episode(EpisodeConfig(object="white_box"))
    with pytest.raises(StageError, match="grasp is not allowed in stage 'idle'"):
        ep.grasp()
    assert ep.can("predict") and not ep.can("transport")
    ep.predict()
    assert ep.stage == Stage.PREDICTED
    ep.estop()
    assert ep.estopped and ep.stage == Stage.ESTOP
    with pytest.raises(StageError, match="E-stop is latched"):
        ep.grasp()
    ep.tick()
    assert np.all(np.isfinite(ep.rig.data.ctrl))
    ep.rearm()
    assert not ep.estopped and ep.can("predict")


def test_unreachable_object_fails_with_a_reason():
    wide = ObjectSpec("crate", "rigid", "box", (0.25, 0.22, 0.08), 0.1, 0.6)
    result = Episode(EpisodeConfig(object=wide)).run()
    assert not result.success
    assert result.failure_reason.startswith("grasp planning failed: too_wide")


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_run_prints_json_metrics():
    proc = run_cli("run", "--object", "tissue", "--scenario", "lift_hold", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    for key in ("success", "f_max_over_g", "g_est_over_g", "mu_est_over_mu", "failure_reason"):
        assert key in data


def test_cli_unknown_object_lists_valid_names():
    proc = run_cli("run", "--object", "teapot")
    assert proc.returncode == 2
    assert "unknown object 'teapot'" in proc.stderr and "white_box" in proc.stderr
    assert "Traceback" not in proc.stderr
