"""Contact-force PID on a simulated compliant contact, limits and bad input."""

import math

import numpy as np
import pytest

from tacdexgrasp.control.force_pid import ForcePID

L1, L2 = 0.05, 0.04  # [m] link lengths of a planar two-joint finger
DT = 1.0 / 30.0  # [s] controller tick (tactile rate)
Q0 = np.array([0.3, 0.6])  # [rad] finger pose where the tip touches the wall
Q_MIN, Q_MAX = np.array([-1.5, -0.2]), np.array([1.5, 2.0])


def tip(q):
    """Fingertip position [m] in the world (x, y, 0)."""
    return np.array(
        [
            L1 * math.cos(q[0]) + L2 * math.cos(q[0] + q[1]),
            L1 * math.sin(q[0]) + L2 * math.sin(q[0] + q[1]),
            0.0,
        ]
    )


def jacobian(q):
    """(3, 2) world fingertip position Jacobian [m/rad]."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12], [0.0, 0.0]])


class SpringWall:
    """Quasi-static plant: position servos of stiffness K [N*m/rad] press a spring wall.

    The wall x = x_wall is a spring of normal stiffness k_n [N/m]; while pressed, the tip
    sticks and a tangential spring k_t [N/m] ties it to its touch-down point, or, with
    `tangential_load` [N], the object pulls the tip along +y with a constant force.
    Each tick the joints settle where K (q_cmd - q) = J^T f (Newton's method).
    """

    def __init__(self, K=2.0, k_n=1000.0, k_t=1000.0, tangential_load=None):
        self.K, self.k_n, self.k_t, self.load = K, k_n, k_t, tangential_load
        self.q = Q0.copy()
        self.x_wall = tip(Q0)[0]  # touching, not yet pressing
        self.anchor = None

    def force(self, q):
        """(3,) world force of the finger on the wall at pose q [N] (zero off the wall)."""
        p = tip(q)
        pen = p[0] - self.x_wall
        if pen <= 0.0:
            return np.zeros(3)
        return self._contact_force(q)

    def _contact_force(self, q):
        p = tip(q)
        anchor = self.anchor if self.anchor is not None else p[1]
        f_t = self.load if self.load is not None else self.k_t * (p[1] - anchor)
        return np.array([self.k_n * (p[0] - self.x_wall), f_t, 0.0])

    def settle(self, q_cmd):
        """Joint pose [rad] where the servos balance the wall for command q_cmd."""
        q_cmd = np.asarray(q_cmd, float)
        if tip(q_cmd)[0] <= self.x_wall:  # the free pose does not reach the wall
            self.q, self.anchor = q_cmd.copy(), None
            return self.q
        if self.anchor is None:  # touch-down: stick where the tip meets the wall
            self.anchor = tip(self.q)[1]
        q = self.q.copy()
        for _ in range(50):  # Newton on the (smooth) in-contact equilibrium

            def residual(x):
                return self.K * (q_cmd - x) - jacobian(x).T @ self._contact_force(x)

            r = residual(q)
            jac = np.column_stack([(residual(q + 1e-7 * e) - r) / 1e-7 for e in np.eye(2)])
            step = np.linalg.solve(jac, -r)
            q = q + step
            if np.linalg.norm(step) < 1e-13:
                break
        self.q = q
        return q


NORMAL = np.array([[1.0, 0.0, 0.0]])


def run_loop(pid, plant, target, ticks):
    """Closed loop at 30 Hz; returns (forces (ticks, 3), commands (ticks, 2), outputs)."""
    q_cmd = plant.q.copy()
    pid.reset(q_cmd)
    forces, commands, outputs = [], [], []
    for _ in range(ticks):
        q = plant.settle(q_cmd)
        f = plant.force(q)
        out = pid.step(q, jacobian(q), np.atleast_2d(target), f[None], normals=NORMAL)
        q_cmd = out.q_cmd
        forces.append(f)
        commands.append(q_cmd)
        outputs.append(out)
    return np.array(forces), np.array(commands), outputs


STUDY_GAINS = dict(
    kp=0.05, ki=5.0, kd=0.0, max_step=0.05, integral_limit=0.1, normal_only=True, base="measured"
)
"""The PID in the paper's form (measured base, PI), as these tests study it."""


def new_pid(n, q_min, q_max, **kwargs):
    return ForcePID(n, q_min, q_max, **{**STUDY_GAINS, **kwargs})


def make_pid(**kwargs):
    return new_pid(2, Q_MIN, Q_MAX, **{"dt": DT, **kwargs})


# ---- tracking -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "K, k_n, seconds", [(2.0, 1000.0, 4), (2.0, 1e5, 4), (4.0, 3000.0, 4), (1.0, 500.0, 10)]
)
def test_normal_force_error_goes_to_zero(K, k_n, seconds):
    """Default gains, sim servo stiffness (2 N*m/rad) and neighbours, soft to near rigid."""
    plant = SpringWall(K=K, k_n=k_n, k_t=k_n)
    forces, _, outputs = run_loop(make_pid(), plant, [1.5, 0.0, 0.0], int(seconds / DT))
    assert abs(forces[-1, 0] - 1.5) < 0.015  # within 1 %
    assert np.all(np.abs(forces[-10:, 0] - 1.5) < 0.02)  # and settled, not passing through
    assert not any(o.held for o in outputs)


def test_without_integral_a_steady_state_error_remains():
    """The integral is what removes the error (kp alone leaves f = K kp/(1 + K kp) f~)."""
    plant = SpringWall(K=2.0, k_n=1e5, k_t=1e5)
    forces, _, _ = run_loop(make_pid(kp=0.2, ki=0.0), plant, [1.5, 0.0, 0.0], 60)
    assert forces[-1, 0] < 1.5 * 0.5  # about 1.5 * 0.4 / 1.4 on a near-rigid wall


def test_full_vector_mode_tracks_tangential_target_too():
    plant = SpringWall(K=2.0, k_n=3000.0, k_t=3000.0)
    target = [1.2, 0.3, 0.0]
    forces, _, _ = run_loop(make_pid(normal_only=False), plant, target, 150)
    np.testing.assert_allclose(forces[-1, :2], target[:2], atol=0.02)


def test_normal_only_ignores_tangential_error():
    plant = SpringWall(K=2.0, k_n=3000.0, k_t=3000.0)
    pid = make_pid(normal_only=True)
    pid.reset(Q0)
    q = plant.settle(Q0)
    f = np.array([[1.0, 0.2, 0.0]])
    a = pid.step(q, jacobian(q), [[1.0, 0.9, 0.0]], f, normals=NORMAL)  # only tangential error
    np.testing.assert_allclose(a.tau, 0.0, atol=1e-15)
    b = make_pid(normal_only=False)
    b.reset(Q0)
    assert np.abs(b.step(q, jacobian(q), [[1.0, 0.9, 0.0]], f).tau).max() > 1e-3


def test_measured_base_creeps_under_tangential_load_command_base_holds():
    """Documented caveat: with base='measured' an unregulated servo deflection is re-based."""
    drift = {}
    for base, kp, ki in (("measured", 0.05, 5.0), ("command", 0.3, 0.0)):
        plant = SpringWall(K=2.0, k_n=3000.0, tangential_load=0.3)
        forces, commands, _ = run_loop(make_pid(base=base, kp=kp, ki=ki), plant, [1.5, 0, 0], 90)
        assert abs(forces[-1, 0] - 1.5) < 0.03, base
        drift[base] = np.abs(commands[-1] - commands[-31]).max()  # over the last second
    assert drift["command"] < 1e-3
    assert drift["measured"] > 0.05


# ---- limits ---------------------------------------------------------------------------------


def test_step_limit_on_every_tick():
    plant = SpringWall(K=2.0, k_n=1000.0)
    pid = make_pid(max_step=0.01, kp=0.2, ki=10.0)
    _, commands, outputs = run_loop(pid, plant, [6.0, 0.0, 0.0], 40)
    steps = np.abs(np.diff(np.vstack([Q0, commands]), axis=0))
    assert steps.max() <= 0.01 + 1e-12
    assert outputs[0].step_limited.any()


def test_joint_limits_hold_and_integrator_does_not_wind_up():
    q_min = Q0 - 0.03  # pressing +x lowers both joints: limits just past the touch pose
    pid = new_pid(2, q_min, Q_MAX, dt=DT)
    plant = SpringWall(K=2.0, k_n=1e5, k_t=1e5)
    forces, commands, outputs = run_loop(pid, plant, [5.0, 0.0, 0.0], 60)  # unreachable
    assert np.all(commands >= q_min - 1e-12) and np.all(commands <= Q_MAX + 1e-12)
    assert all(outputs[-1].at_limit) and forces[-1, 0] < 4.0  # the limit, not the target, rules
    assert np.all(np.abs(pid.integral) <= pid.integral_limit + 1e-12)
    # target becomes reachable again: recovers promptly (no wound-up integral to unwind)
    q_cmd = commands[-1]
    forces = []
    for _ in range(60):
        q = plant.settle(q_cmd)
        f = plant.force(q)
        q_cmd = pid.step(q, jacobian(q), [[0.5, 0, 0]], f[None], normals=NORMAL).q_cmd
        forces.append(f[0])
    assert abs(forces[-1] - 0.5) < 0.01


def test_integral_clamp():
    pid = new_pid(1, [-10.0], [10.0], kp=0.0, ki=1.0, integral_limit=0.05, max_step=10.0)
    pid.reset([0.0])
    for _ in range(100):
        out = pid.step([0.0], [[1.0], [0.0], [0.0]], [[1.0, 0, 0]], [[0.0, 0, 0]], [[1, 0, 0]])
    assert pid.integral[0] == pytest.approx(0.05)
    assert out.q_cmd[0] == pytest.approx(0.05)


def test_pid_terms_follow_the_formula():
    """q_cmd = q + kp tau + ki int(tau dt) + kd dtau/dt on a one-joint unit lever."""
    kp, ki, kd, dt = 0.1, 2.0, 0.01, 0.05
    pid = new_pid(1, [-10.0], [10.0], kp=kp, ki=ki, kd=kd, dt=dt, max_step=10.0)
    pid.reset([0.0])
    J = [[0.5], [0.0], [0.0]]
    integral, tau_prev = 0.0, None
    for q, err in ((0.1, 1.0), (0.2, 0.4), (0.15, -0.3)):
        out = pid.step([q], J, [[2.0 + err, 0, 0]], [[2.0, 0, 0]], [[1, 0, 0]])
        tau = 0.5 * err
        integral += tau * dt
        dtau = 0.0 if tau_prev is None else (tau - tau_prev) / dt
        tau_prev = tau
        assert out.tau[0] == pytest.approx(tau)
        assert out.q_cmd[0] == pytest.approx(q + kp * tau + ki * integral + kd * dtau)


# ---- fingers and masks ----------------------------------------------------------------------


def test_finger_losing_contact_resets_its_integrator_and_holds():
    J = np.zeros((6, 4))
    J[0:3, 0:2] = [[0.05, 0.03], [0.0, 0.01], [0.0, 0.0]]  # finger A drives joints 0, 1
    J[3:6, 2:4] = [[-0.05, -0.03], [0.0, 0.01], [0.0, 0.0]]  # finger B drives joints 2, 3
    pid = new_pid(4, -2.0, 2.0, finger_joints=[[0, 1], [2, 3]], dt=DT)
    q = np.zeros(4)
    pid.reset(q)
    normals = [[1, 0, 0], [-1, 0, 0]]
    target, real = [[1.0, 0, 0], [-1.0, 0, 0]], [[0.5, 0, 0], [-0.5, 0, 0]]
    for _ in range(5):
        out = pid.step(q, J, target, real, normals)
    assert np.all(pid.integral != 0)
    held = out.q_cmd.copy()
    nan_real = [[0.5, 0, 0], [np.nan, np.nan, np.nan]]  # B's pad is gone: ignored, not held
    out = pid.step(q, J, target, nan_real, normals, active=[True, False])
    assert not out.held
    assert np.all(pid.integral[2:] == 0) and np.all(pid.integral[:2] != 0)
    np.testing.assert_array_equal(out.q_cmd[2:], held[2:])
    assert np.all(out.q_cmd[:2] != held[:2])  # A keeps regulating


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["q", "jacobian", "f_real", "f_target", "normals", "dt"])
def test_non_finite_input_holds_last_safe_command(bad):
    plant = SpringWall()
    pid = make_pid()
    _, commands, _ = run_loop(pid, plant, [1.0, 0, 0], 5)
    last = commands[-1].copy()
    integral = pid.integral.copy()
    q = plant.q.copy()
    args = dict(q=q, jacobian=jacobian(q), f_target=[[1.0, 0, 0]], f_real=[[0.8, 0, 0]])
    args["normals"], dt = NORMAL, None
    if bad == "q":
        args["q"] = np.array([np.nan, 0.1])
    elif bad == "jacobian":
        args["jacobian"] = np.full((3, 2), np.inf)
    elif bad == "f_real":
        args["f_real"] = [[np.nan, 0, 0]]
    elif bad == "f_target":
        args["f_target"] = [[np.inf, 0, 0]]
    elif bad == "normals":
        args["normals"] = [[np.nan, 0, 0]]
    else:
        dt = 0.0
    out = pid.step(**args, dt=dt)
    assert out.held and out.reason
    np.testing.assert_array_equal(out.q_cmd, last)
    np.testing.assert_array_equal(pid.integral, integral)  # no state change on a held tick
    assert np.all(np.isfinite(out.q_cmd)) and np.all(np.isfinite(out.tau))
    # valid input resumes control
    assert not pid.step(q, jacobian(q), [[1.0, 0, 0]], [[0.8, 0, 0]], NORMAL).held


def test_nan_stream_never_outputs_nan():
    rng = np.random.default_rng(0)
    plant = SpringWall()
    pid = make_pid()
    q_cmd = Q0.copy()
    pid.reset(q_cmd)
    for _ in range(200):
        q = plant.settle(q_cmd)
        f = plant.force(q)[None].copy()
        J = jacobian(q)
        if rng.random() < 0.3:
            f[0, rng.integers(3)] = np.nan
        if rng.random() < 0.1:
            J[rng.integers(3), rng.integers(2)] = np.inf
        out = pid.step(q, J, [[1.0, 0, 0]], f, NORMAL)
        assert np.all(np.isfinite(out.q_cmd))
        assert np.all(out.q_cmd >= Q_MIN) and np.all(out.q_cmd <= Q_MAX)
        q_cmd = out.q_cmd
    assert abs(plant.force(plant.q)[0] - 1.0) < 0.05  # still regulating between NaN frames


def test_no_safe_command_yet_raises():
    pid = make_pid()
    with pytest.raises(ValueError, match="reset"):
        pid.step([np.nan, 0.0], jacobian(Q0), [[1.0, 0, 0]], [[0.0, 0, 0]], NORMAL)
    # with finite q but bad forces, holding the current pose is the safe command
    out = pid.step(Q0, jacobian(Q0), [[1.0, 0, 0]], [[np.nan, 0, 0]], NORMAL)
    assert out.held
    np.testing.assert_array_equal(out.q_cmd, Q0)


def test_caller_bugs_raise_clear_errors():
    pid = make_pid()
    pid.reset(Q0)
    with pytest.raises(ValueError, match="normals"):
        pid.step(Q0, jacobian(Q0), [[1.0, 0, 0]], [[0.0, 0, 0]])
    with pytest.raises(ValueError, match="jacobian must have shape"):
        pid.step(Q0, np.ones((4, 2)), [[1.0, 0, 0]], [[0.0, 0, 0]], NORMAL)
    with pytest.raises(ValueError, match="f_real must have shape"):
        pid.step(Q0, jacobian(Q0), [[1.0, 0, 0]], [[0.0, 0, 0]] * 2, NORMAL)
    for kwargs in (dict(kp=-1.0), dict(max_step=0.0), dict(base="nope"), dict(dt=-1.0)):
        with pytest.raises(ValueError):
            make_pid(**kwargs)
    with pytest.raises(ValueError):
        new_pid(2, [1.0, 0.0], [0.0, 1.0])


def _pinch_step(internal_only: bool, normals) -> np.ndarray:
    """tau of one tick: two opposing contacts whose pads read 7 % high and 5 % low, each
    contact driven by its own three joints (J = I), targets 1 N each along the normals."""
    pid = ForcePID(
        6, -np.ones(6), np.ones(6), kp=0.1, ki=0.0, kd=0.0, max_step=0.5, integral_limit=1.0,
        normal_only=True, base="command", internal_only=internal_only,
    )
    n = np.asarray(normals, float)
    target = n * 1.0
    measured = n * np.array([[1.07], [0.95]])
    return pid.step(np.zeros(6), np.eye(6), target, measured, n).tau.reshape(2, 3)


def test_squeeze_only_tracking_removes_the_net_force_error():
    normals = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]
    plain = _pinch_step(False, normals)
    # the plain PID opens one finger and closes the other: both move along -x together
    assert plain[0, 0] < 0 and plain[1, 0] < 0
    tau = _pinch_step(True, normals)
    # squeeze only: the mean squeeze error (+0.01 N too much) is taken off both fingers
    np.testing.assert_allclose(tau.sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(tau[:, 0], [-0.01, 0.01], atol=1e-12)


def test_squeeze_only_tracking_keeps_a_consistent_squeeze_error():
    # both pads read 10 % low: that is a squeeze error, realisable, and kept whole
    n = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    pid = ForcePID(
        6, -np.ones(6), np.ones(6), kp=0.1, ki=0.0, kd=0.0, max_step=0.5, integral_limit=1.0,
        normal_only=True, base="command", internal_only=True,
    )
    tau = pid.step(np.zeros(6), np.eye(6), n, 0.9 * n, n).tau.reshape(2, 3)
    np.testing.assert_allclose(tau, 0.1 * n, atol=1e-12)


def test_squeeze_only_tracking_keeps_the_error_when_only_one_side_is_measured():
    # three pads on one side (the opposing pad out of use): their push is against something
    # unmeasured, so their whole error is kept
    n = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.98, 0.2, 0.0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pid = ForcePID(
        9, -np.ones(9), np.ones(9), kp=0.1, ki=0.0, kd=0.0, max_step=0.5, integral_limit=1.0,
        normal_only=True, base="command", internal_only=True,
    )
    tau = pid.step(np.zeros(9), np.eye(9), n, 0.9 * n, n).tau.reshape(3, 3)
    np.testing.assert_allclose(tau, 0.1 * n, atol=1e-12)


def test_closed_squeeze_python_floats_match_numpy_form():
    """The Python-float squeeze test decides as the numpy form over random contact sets
    (opposed, parallel and zero normals, partial masks), except within 1e-12 N of the
    threshold, where the two sums' orders may round either way."""
    from tacdexgrasp.control.force_pid import (
        SQUEEZE_CLOSED,
        _closed_squeeze,
        _closed_squeeze_reference,
    )

    rng = np.random.default_rng(7)
    decided = {True: 0, False: 0}
    for trial in range(3000):
        m = int(rng.integers(1, 6))
        normals = rng.normal(size=(m, 3))
        if trial % 3 == 0:
            normals[1:] = -normals[0] + 0.2 * rng.normal(size=(m - 1, 3))  # opposed pads
        if trial % 97 == 0:
            normals[0] = 0.0  # a zero normal: no direction
        measured = rng.normal(size=(m, 3)) * rng.uniform(0.1, 3.0)
        act = rng.random(m) < 0.8
        for nrm in (normals, None):
            with np.errstate(invalid="ignore", divide="ignore"):
                want = _closed_squeeze_reference(nrm, measured, act)
            got = _closed_squeeze(nrm, measured, act)
            if got != want:  # only at the threshold itself
                f = measured[act]
                if nrm is not None:
                    n = nrm[act] / np.linalg.norm(nrm[act], axis=1, keepdims=True)
                    f = np.sum(f * n, axis=1, keepdims=True) * n
                total = np.linalg.norm(f, axis=1).sum()
                assert abs(np.linalg.norm(f.sum(axis=0)) - SQUEEZE_CLOSED * total) < 1e-12
            decided[want] += 1
    assert decided[True] > 300 and decided[False] > 300  # both outcomes exercised


def test_internal_part_closed_form_within_1e_12_of_svd(monkeypatch):
    """The net-force removal with the closed-form pseudo-inverse gives the SVD's errors to
    within 1e-12 N, over pinches (one direction kept) and spread grasps (all three), with
    and without normals and partial masks; the sum of what is left is the SVD's."""
    from tacdexgrasp.control import force_pid

    rng = np.random.default_rng(11)
    worst, closed = 0.0, 0
    for trial in range(600):
        m = int(rng.integers(2, 6))
        spread = 0.05 if trial % 2 else 1.0
        n = np.array([0.0, 0.0, 1.0]) + spread * rng.normal(size=(m, 3))
        n[::2] *= -1.0
        unit = n / np.linalg.norm(n, axis=1, keepdims=True)
        err = rng.normal(size=(m, 3)) * 2.0
        act = rng.random(m) < 0.85
        for u in (unit, None):
            got = force_pid._internal_part(err, u, act)
            with monkeypatch.context() as mp:
                mp.setattr(force_pid, "pinv_psd3", lambda a, rcond: None)  # the SVD's path
                want = force_pid._internal_part(err, u, act)
            worst = max(worst, float(np.max(np.abs(got - want))))
            closed += force_pid.pinv_psd3(
                (np.broadcast_to(np.eye(3), (m, 3, 3)) if u is None else
                 u[:, :, None] * u[:, None, :] * act[:, None, None]).sum(axis=0), 0.1,
            ) is not None
    assert worst <= 1e-12
    assert closed > 600  # most cases took the closed form


def test_squeeze_only_tracking_drives_a_shift_between_two_fingers_on_one_side():
    # a ball held by the thumb against the index and the middle, whose normals are 54 deg
    # apart (+-27 deg about the squeeze axis): the index reads 0.3 N short, the middle 0.3 N
    # over. Their net error lies across the squeeze axis, where the three contacts' normals
    # project to 0.16 of the squeeze axis' weight: friction carries that net, so the shift
    # is a squeeze the fingers can set and is kept (the small ball, seed 3: with it removed
    # the index stayed at 0.13 N against its 0.41 N target and the ball turned 14 deg)
    half = np.radians(27.0)
    n = np.array([[1.0, 0.0, 0.0], [-np.cos(half), np.sin(half), 0.0],
                  [-np.cos(half), -np.sin(half), 0.0]])
    target = n * np.array([[0.6], [0.4], [0.2]])
    measured = n * np.array([[0.6], [0.1], [0.5]])
    pid = ForcePID(
        9, -np.ones(9), np.ones(9), kp=0.1, ki=0.0, kd=0.0, max_step=0.5, integral_limit=1.0,
        normal_only=True, base="command", internal_only=True,
    )
    tau = pid.step(np.zeros(9), np.eye(9), target, measured, n).tau.reshape(3, 3)
    # the index is pushed in along its normal and the middle backed off, by most of the error
    assert tau[1] @ n[1] > 0.8 * 0.1 * 0.3
    assert tau[2] @ n[2] < -0.8 * 0.1 * 0.3
    # and a common error along the squeeze axis (every pad 5 % high) is still taken out
    tau = pid.step(np.zeros(9), np.eye(9), target, 1.05 * target, n).tau.reshape(3, 3)
    assert abs(tau.sum(axis=0)[0]) < 1e-9
