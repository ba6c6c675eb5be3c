"""The controller as blocks: compositions, nested parameters, live rebuilds, presets."""

import json

import numpy as np
import pytest
from test_methods import FINGERS, KIN, frame, observe, started

from tacdexgrasp.control.blocks import BlindEstimator
from tacdexgrasp.control.cone_allocation import ConeAllocation
from tacdexgrasp.control.heuristic_split import HeuristicSplit
from tacdexgrasp.control.params import ControllerParams, read_preset
from tacdexgrasp.control.registry import COMPOSITIONS, make_method
from tacdexgrasp.control.trackers import OpenLoopTracker, PidTracker


def test_ablations_are_block_swaps():
    paper = make_method("tacdexgrasp", ControllerParams(), KIN.lower, KIN.upper)
    no_pid = make_method("no-pid", ControllerParams(), KIN.lower, KIN.upper)
    no_socp = make_method("no-socp", ControllerParams(), KIN.lower, KIN.upper)
    assert isinstance(paper.allocator, ConeAllocation) and isinstance(paper.tracker, PidTracker)
    assert isinstance(no_pid.allocator, ConeAllocation)
    assert isinstance(no_pid.tracker, OpenLoopTracker)
    assert isinstance(no_socp.allocator, HeuristicSplit)
    assert isinstance(no_socp.tracker, PidTracker)
    assert type(paper.estimator) is type(no_pid.estimator) is type(no_socp.estimator)
    bodex = make_method("bodex", ControllerParams(), KIN.lower, KIN.upper)
    assert bodex.allocator is None and isinstance(bodex.estimator, BlindEstimator)


class _Reading:
    """ControllerParams that note the top-level fields read through them."""

    def __init__(self, params: ControllerParams) -> None:
        self._params, self.read = params, set()

    def __getattr__(self, name):
        self.read.add(name)
        return getattr(self._params, name)


@pytest.mark.parametrize("method", sorted(COMPOSITIONS))
def test_each_block_reads_what_it_declares(method):
    """A block's `reads` (the parameter blocks whose live change rebuilds it) are exactly the
    fields its `build` takes from the parameters: a block that started reading another would
    otherwise miss that block's live changes."""
    composition = COMPOSITIONS[method]
    for block in ("closing", "estimator", "allocator", "tracker"):
        cls = getattr(composition, block)
        if cls is None:
            assert composition.reads(block) == ()
            continue
        params = _Reading(ControllerParams())
        extra = (np.zeros(16), np.full(16, 0.1), FINGERS) if block == "closing" else ()
        built = cls.build(params, KIN.lower, KIN.upper, *extra)
        assert isinstance(built, cls)
        assert params.read == set(composition.reads(block)), (method, block)


def test_every_default_lives_in_the_params():
    """The blocks take their settings from ControllerParams, not from defaults of their own."""
    p = ControllerParams()
    method = make_method("tacdexgrasp", p, KIN.lower, KIN.upper)
    pid = method.tracker.pid
    assert pid.kp[0] == p.tracker.kp and pid.ki[0] == p.tracker.ki and pid.base == "command"
    friction = method.estimator.friction
    assert friction.force_threshold == p.estimator.friction_threshold
    assert method.estimator.weight.force_threshold == p.estimator.weight_threshold


def test_a_live_change_rebuilds_only_the_blocks_it_touches_and_keeps_their_state():
    method = started("tacdexgrasp")
    for k in range(1, 6):
        method.transport_step(observe(frame(k, ft=(0.3, 0.2))))
    estimator, allocator, tracker = method.estimator, method.allocator, method.tracker
    mu_before, mass_before = estimator.mu, estimator.mass
    method.update_params(method.params.with_changes(beta1=0.2))
    assert method.allocator is not allocator and method.allocator.params.beta1 == 0.2
    assert method.allocator.f_prev.keys() == allocator.f_prev.keys()
    assert method.estimator is estimator and method.tracker is tracker
    method.update_params(method.params.with_changes(mu_window=3, kp=0.1))
    assert method.estimator is not estimator and method.tracker is not tracker
    assert method.estimator.mu == mu_before and method.estimator.mass == mass_before
    assert method.estimator.friction.window == 3
    assert method.tracker.pid.kp[0] == 0.1
    np.testing.assert_array_equal(method.tracker.pid.integral, tracker.pid.integral)


def test_changes_by_flat_name_or_by_block_agree():
    p = ControllerParams()
    assert p.with_changes(beta1=0.3) == p.with_changes(allocator={"beta1": 0.3})
    assert p.with_changes(kp=0.1).get("kp") == 0.1
    with pytest.raises(ValueError, match="unknown parameter 'bta1'"):
        p.with_changes(bta1=0.3)
    with pytest.raises(ValueError, match="unknown tracker parameter"):
        p.with_changes(tracker={"beta1": 0.3})
    with pytest.raises(ValueError, match="kp must be a number"):
        p.with_changes(kp=True)


def test_presets_round_trip_and_old_flat_presets_load_with_a_message(tmp_path):
    p = ControllerParams().with_changes(beta1=0.07, mu_window=40, solver="pyramid")
    assert ControllerParams.load(p.save(tmp_path / "nested.json")) == p
    toml = tmp_path / "nested.toml"
    toml.write_text('contact_threshold = 0.15\n[allocator]\nbeta2 = 0.02\n[tracker]\nkp = 0.3\n')
    report = read_preset(toml)
    assert report.notes == () and report.params.allocator.beta2 == 0.02
    assert report.params.contact_threshold == 0.15 and report.params.tracker.kp == 0.3
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"beta1": 0.07, "allocator": "pyramid", "contact_threshold": 0.2}))
    report = read_preset(old)
    assert report.params.allocator.solver == "pyramid" and report.params.allocator.beta1 == 0.07
    assert report.params.estimator.weight_threshold == 0.2
    assert any("flat layout" in n for n in report.notes)
    assert any("allocator.solver" in n for n in report.notes)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"tracker": {"kp": -1}}))
    with pytest.raises(ValueError, match=r"bad.json.*kp must be in \[0, 1\], got -1"):
        read_preset(bad)


@pytest.mark.parametrize("name", sorted(COMPOSITIONS))
def test_every_method_holds_its_last_command_without_contact(name):
    method = started(name)
    for k in range(40):
        method.closing_step(observe(frame(k)))
    first = method.transport_step(observe(frame(50)))
    empty = frame(51, fn=0.0, ft=(0.0, 0.0))
    held = method.transport_step(observe(empty))
    assert held.target_forces == {}
    if name != "bodex":  # fingers of the grasp without a target keep closing
        assert not np.array_equal(held.q_target, first.q_target)
    assert np.all(np.isfinite(held.q_target))
    assert set(first.target_forces) <= set(FINGERS)


@pytest.mark.parametrize(
    "change",
    [dict(kp=1000), dict(gamma_up=1e6), dict(mu_window=1e9), dict(n1=100_000_000),
     dict(kp=True), dict(mu_window=2.5), dict(beta1=float("nan")), dict(contact_threshold=-1)],
)
def test_values_outside_their_physical_range_are_refused_naming_the_range(change):
    name = next(iter(change))
    with pytest.raises(ValueError, match=rf"{name} must be (in \[|a number|a whole number)"):
        ControllerParams().with_changes(**change)
