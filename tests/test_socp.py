"""Force allocation: the problem value object, the exact SOCP and the pyramid QP."""

import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize

from tacdexgrasp.control.allocation import (
    AllocationError,
    AllocationProblem,
    AllocationSolution,
    tighten_lower_bounds,
)
from tacdexgrasp.control.contact import Contact, tangent_basis
from tacdexgrasp.control.pyramid import PyramidAllocator
from tacdexgrasp.control.socp import SocpAllocator, conic_program

pytestmark = pytest.mark.xdist_group("socp")  # module fixtures, tests in order

CONE_TOL = 1e-6  # [N] solver feasibility tolerance on forces of order 1 N


def basis(normal, d=None):
    """[n d c] for a normal (and optionally a chosen first tangent d)."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    if d is None:
        d, c = tangent_basis(n)
    else:
        d = np.asarray(d, float)
        c = np.cross(n, d)
    return np.column_stack((n, d, c))


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def random_problem(rng, m, beta1=None, beta2=None):
    """A random feasible problem: random contact frames, roughly upward load, loose bounds."""
    bases = np.array([random_rotation(rng) for _ in range(m)])
    gamma_up = rng.uniform(0.5, 3.0)
    return AllocationProblem(
        bases=bases,
        mu=rng.uniform(0.2, 1.2),
        gravity_support=rng.normal([0.0, 0.0, 1.0], 0.5) * rng.uniform(0.1, 3.0),
        f_prev=rng.normal(0.0, 0.5, (m, 3)),
        gamma_low=rng.uniform(0.0, 0.9 * gamma_up, m) * rng.integers(0, 2, m),
        gamma_up=gamma_up,
        beta1=rng.uniform(0.0, 0.2) if beta1 is None else beta1,
        beta2=rng.uniform(1e-3, 0.1) if beta2 is None else beta2,
    )


def two_finger_problem(weight, mu, gl, gu, beta1, beta2, tangent_angle=0.0):
    """Contacts at -x and +x pushing inward; tangents rotated by `tangent_angle` about n."""
    s, c = math.sin(tangent_angle), math.cos(tangent_angle)
    b1 = basis([1, 0, 0], d=[0, c, s])
    b2 = basis([-1, 0, 0], d=[0, -s, c])
    return AllocationProblem(
        np.array([b1, b2]), mu, [0, 0, weight], np.zeros((2, 3)), [gl, gl], gu, beta1, beta2
    )


def two_finger_optimum(weight, mu, gl, gu, b):
    """Analytic optimum (normal force, vertical tangential force) per finger.

    With f_prev = 0 the objective is (2t - W)^2 + b (2 t^2 + 2 n^2), b = beta1 + beta2,
    t <= mu n, gl <= n <= gu. Cone active: t = W / (2 + b (1 + 1/mu^2)), n = t / mu; the
    bounds clip n, and then t = min(W / (2 + b), mu n).
    """
    t_cone = weight / (2.0 + b * (1.0 + 1.0 / mu**2))
    n = min(max(t_cone / mu, gl), gu)
    t = min(weight / (2.0 + b), mu * n)
    return n, t


@pytest.fixture(scope="module")
def socp():
    return SocpAllocator()


@pytest.fixture(scope="module")
def pyramid():
    return PyramidAllocator()


# ---- the value object ---------------------------------------------------------------------


def test_problem_validation_names_the_fault():
    good = dict(
        bases=np.eye(3)[None],
        mu=0.5,
        gravity_support=[0, 0, 1],
        f_prev=np.zeros((1, 3)),
        gamma_low=[0.0],
    )
    AllocationProblem(**good)
    cases = [
        (dict(mu=0.0), "mu must be > 0"),
        (dict(mu=-0.3), "mu must be > 0"),
        (dict(mu=float("nan")), "mu must be finite"),
        (dict(gravity_support=[0, np.nan, 1]), "gravity_support must be finite"),
        (dict(f_prev=np.full((1, 3), np.inf)), "f_prev must be finite"),
        (dict(gamma_up=0.0), "gamma_up must be > 0"),
        (dict(gamma_low=[-0.1]), "gamma_low must be >= 0"),
        (dict(bases=np.zeros((0, 3, 3)), f_prev=np.zeros((0, 3))), "number of contacts"),
        (dict(bases=np.tile(np.eye(3), (6, 1, 1)), f_prev=np.zeros((6, 3))), "1..5"),
        (dict(bases=(np.eye(3) * [1, 1, 1.1])[None]), "orthonormal"),
        (dict(bases=np.diag([1.0, 1.0, -1.0])[None]), "right-handed"),
        (dict(beta1=-1.0), "beta1 and beta2"),
        (dict(f_prev=np.zeros((2, 3))), "f_prev must have shape"),
    ]
    for change, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)):
            AllocationProblem(**{**good, **change})


def test_problem_arrays_are_read_only_copies():
    bases = np.eye(3)[None].copy()
    p = AllocationProblem(bases, 0.5, [0, 0, 1], np.zeros((1, 3)), 0.0)
    bases[0, 0, 0] = 7.0
    assert p.bases[0, 0, 0] == 1.0
    assert p.gamma_low.shape == (1,)
    with pytest.raises(ValueError):
        p.f_prev[0, 0] = 1.0


def test_conic_program_encodes_objective_and_constraints():
    rng = np.random.default_rng(1)
    for m in (1, 3, 5):
        p = random_problem(rng, m)
        prog = conic_program(p)
        n = 3 * m
        assert prog.P.nnz == n * (n + 1) // 2  # fixed dense upper triangle, zeros kept
        P = prog.P.toarray()
        assert np.allclose(P, np.triu(P))
        P_full = P + P.T - np.diag(np.diag(P))
        f = rng.normal(size=(m, 3))
        x = f.ravel()
        assert 0.5 * x @ P_full @ x + prog.q @ x + prog.constant == pytest.approx(
            p.objective(f), rel=1e-12, abs=1e-12
        )
        s = prog.b - prog.A @ x
        assert prog.cone_dims == (("nonneg", 2 * m),) + (("soc", 3),) * m
        np.testing.assert_allclose(s[0 : 2 * m : 2], f[:, 0] - p.gamma_low)
        np.testing.assert_allclose(s[1 : 2 * m : 2], p.gamma_up - f[:, 0])
        cone = s[2 * m :].reshape(m, 3)
        np.testing.assert_allclose(cone, np.column_stack((p.mu * f[:, 0], f[:, 1], f[:, 2])))


def test_from_contacts_uses_contact_bases():
    contacts = [
        Contact.from_normal("thumb", [0, 0, 0], [1, 0, 0], [0, 0, 0]),
        Contact.from_normal("index", [0.05, 0, 0], [-1, 0.2, 0], [0, 0, 0]),
    ]
    p = AllocationProblem.from_contacts(contacts, 0.5, [0, 0, 1.0])
    np.testing.assert_allclose(p.bases[1], contacts[1].basis)
    assert p.f_prev.shape == (2, 3) and not p.f_prev.any()


# ---- known optima ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "weight, mu, gl, gu, beta1, beta2",
    [
        (1.0, 0.5, 0.0, 2.5, 0.0, 0.01),  # cone active
        (1.0, 0.5, 0.0, 2.5, 0.05, 0.01),  # cone active, smoothing with f_prev = 0
        (0.5, 0.8, 1.5, 2.5, 0.0, 0.02),  # lower bound active, cone slack
        (1.0, 0.5, 0.9, 2.5, 0.0, 0.01),  # lower bound and cone active
        (3.0, 0.4, 0.0, 2.0, 0.0, 0.01),  # upper bound: the load cannot be carried
        (2.0, 1.0, 0.0, 2.5, 0.1, 0.1),  # heavy penalties
    ],
)
def test_two_opposing_contacts_match_closed_form(socp, weight, mu, gl, gu, beta1, beta2):
    p = two_finger_problem(weight, mu, gl, gu, beta1, beta2)
    n, t = two_finger_optimum(weight, mu, gl, gu, beta1 + beta2)
    sol = socp.solve(p)
    assert sol.status == "Solved"
    # contact 1: c = +z carries t; contact 2: d = +z carries t
    expected = np.array([[n, 0.0, t], [n, t, 0.0]])
    np.testing.assert_allclose(sol.forces_local, expected, atol=2e-5)
    np.testing.assert_allclose(sol.balance_residual, [0, 0, 2 * t - weight], atol=4e-5)
    assert sol.objective == pytest.approx(p.objective(expected), abs=1e-7)


def test_two_opposing_contacts_pyramid_at_vertices_and_facets(pyramid):
    weight, mu, beta2 = 1.0, 0.5, 1e-4
    n, t = two_finger_optimum(weight, mu, 0.0, 2.5, beta2)
    # load along a pyramid vertex (tangent axis): the square pyramid costs nothing extra
    at_vertex = pyramid.solve(two_finger_problem(weight, mu, 0.0, 2.5, 0.0, beta2))
    np.testing.assert_allclose(at_vertex.normal_forces, [n, n], atol=2e-5)
    # load at 45 degrees between the tangent axes: on a facet, sqrt(2) more normal force
    rotated = two_finger_problem(weight, mu, 0.0, 2.5, 0.0, beta2, tangent_angle=math.pi / 4)
    exact = SocpAllocator().solve(rotated)
    facet = pyramid.solve(rotated)
    assert exact.balance_residual_norm < 1e-3 and facet.balance_residual_norm < 1e-3
    np.testing.assert_allclose(exact.normal_forces, [n, n], atol=2e-5)
    ratio = facet.normal_forces / exact.normal_forces
    np.testing.assert_allclose(ratio, math.sqrt(2.0), rtol=2e-3)


def four_finger_problem(weight, mu, rotation=None, beta2=0.01):
    rotation = np.eye(3) if rotation is None else rotation
    normals = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
    bases = np.array([rotation @ basis(v) for v in normals])
    return AllocationProblem(
        bases, mu, rotation @ [0, 0, weight], np.zeros((4, 3)), 0.0, 2.5, 0.0, beta2
    )


def test_symmetric_four_contact_grasp(socp):
    weight, mu, b = 1.2, 0.6, 0.01
    sol = socp.solve(four_finger_problem(weight, mu, beta2=b))
    world = sol.forces_world
    t = weight / (4.0 + b * (1.0 + 1.0 / mu**2))  # cone active, as for two fingers
    np.testing.assert_allclose(world[:, 2], t, atol=2e-5)  # equal vertical shares
    np.testing.assert_allclose(sol.normal_forces, t / mu, atol=2e-5)  # equal squeeze
    np.testing.assert_allclose(world[:, :2].sum(axis=0), 0.0, atol=1e-6)  # squeeze cancels
    assert sol.balance_residual_norm == pytest.approx(weight - 4 * t, abs=5e-5)


def test_solution_is_rotation_equivariant(socp):
    rng = np.random.default_rng(4)
    base = socp.solve(four_finger_problem(1.0, 0.5))
    for _ in range(5):
        R = random_rotation(rng)
        sol = socp.solve(four_finger_problem(1.0, 0.5, rotation=R))
        np.testing.assert_allclose(sol.forces_local, base.forces_local, atol=5e-5)
        np.testing.assert_allclose(sol.forces_world, base.forces_world @ R.T, atol=5e-5)


# ---- random problems ------------------------------------------------------------------------


def test_cone_and_bounds_hold_on_random_problems(socp):
    rng = np.random.default_rng(7)
    worst_cone = worst_bound = 0.0
    for k in range(400):
        p = random_problem(rng, 1 + k % 5)
        sol = socp.solve(p)
        assert sol.status == "Solved"
        worst_cone = max(worst_cone, p.cone_violation(sol.forces_local).max())
        worst_bound = max(worst_bound, p.bound_violation(sol.forces_local).max())
        np.testing.assert_allclose(sol.forces_world, p.world_forces(sol.forces_local))
        assert sol.objective == pytest.approx(p.objective(sol.forces_local))
    assert worst_cone <= CONE_TOL
    assert worst_bound <= CONE_TOL


def test_socp_optimum_beats_an_independent_nlp_solver(socp):
    """SLSQP on the same problem (cone as mu^2 f_n^2 - |f_t|^2 >= 0) never does better."""
    rng = np.random.default_rng(11)
    compared = agree = 0
    for k in range(25):
        p = random_problem(rng, 1 + k % 4)
        m = p.n_contacts
        sol = socp.solve(p)

        def cone(x, p=p):
            f = x.reshape(-1, 3)
            return p.mu**2 * f[:, 0] ** 2 - f[:, 1] ** 2 - f[:, 2] ** 2

        x0 = np.column_stack(
            (np.full(m, 0.5 * (p.gamma_low.max() + p.gamma_up)), np.zeros((m, 2)))
        ).ravel()
        bounds = [
            (gl, p.gamma_up) if j == 0 else (None, None) for gl in p.gamma_low for j in range(3)
        ]
        ref = minimize(
            lambda x, p=p: p.objective(x.reshape(-1, 3)),
            x0,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "ineq", "fun": cone}],
            options={"ftol": 1e-12, "maxiter": 500},
        )
        f_ref = ref.x.reshape(-1, 3)
        if p.cone_violation(f_ref).max() > 1e-7:  # only compare with feasible references
            continue
        compared += 1
        assert sol.objective <= p.objective(f_ref) + 1e-7
        agree += abs(sol.objective - p.objective(f_ref)) < 1e-6
    assert compared >= 20 and agree >= compared // 2  # mostly the very same optimum


def test_exact_cone_objective_never_worse_than_pyramid(socp, pyramid):
    rng = np.random.default_rng(3)
    pyramid8 = PyramidAllocator(k=8)
    for k in range(150):
        p = random_problem(rng, 1 + k % 5)
        exact, pyr4, pyr8 = socp.solve(p), pyramid.solve(p), pyramid8.solve(p)
        assert p.cone_violation(pyr4.forces_local).max() <= CONE_TOL  # inscribed: conservative
        assert exact.objective <= pyr8.objective + 1e-7
        assert pyr8.objective <= pyr4.objective + 1e-7  # the square is inside the octagon


def test_exact_cone_carries_any_load_the_pyramid_carries(socp, pyramid):
    """Same normal-force cap, tiny beta: the cone's balance residual is never larger."""
    rng = np.random.default_rng(5)
    strictly_better = 0
    for k in range(120):
        m = 2 + k % 4
        p = random_problem(rng, m, beta1=0.0, beta2=1e-7)
        p = AllocationProblem(
            p.bases, p.mu, p.gravity_support, p.f_prev, 0.0, rng.uniform(0.2, 1.5), 0.0, 1e-7
        )
        r_exact = socp.solve(p).balance_residual_norm
        r_pyr = pyramid.solve(p).balance_residual_norm
        assert r_exact <= r_pyr + 1e-4
        strictly_better += r_exact < r_pyr - 1e-3
    assert strictly_better > 10  # the comparison is informative, not all zero residuals


def test_pyramid_needs_more_squeeze_for_a_generic_load(socp, pyramid):
    """Opposed grasp, load off the pyramid vertices: sum of normal forces strictly larger."""
    rng = np.random.default_rng(9)
    for _ in range(20):
        angle = rng.uniform(0.2, math.pi / 2 - 0.2)
        p = two_finger_problem(rng.uniform(0.3, 1.5), rng.uniform(0.4, 1.0), 0, 2.5, 0, 1e-4, angle)
        exact, pyr = socp.solve(p), pyramid.solve(p)
        assert exact.balance_residual_norm < 1e-3 and pyr.balance_residual_norm < 1e-3
        assert exact.normal_forces.sum() < pyr.normal_forces.sum()


# ---- solver reuse ---------------------------------------------------------------------------


def test_reused_solver_matches_fresh_solver_over_a_sequence():
    """Data updates take effect: same answers as a fresh solver, problem after problem.

    Agreement is to solver accuracy: with default tolerances a fresh solve itself differs
    from a tight-tolerance reference by up to ~1e-4 N along flat directions of the
    objective (small beta2), while objectives agree to ~1e-9.
    """
    rng = np.random.default_rng(2)
    reused, fresh = SocpAllocator(), SocpAllocator(reuse=False)
    for k in range(120):
        p = random_problem(rng, [4, 4, 2, 5, 4, 1][k % 6])
        a, b = reused.solve(p), fresh.solve(p)
        np.testing.assert_allclose(a.forces_local, b.forces_local, atol=3e-4)
        assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-8)
    assert reused.rebuilds == 0
    assert set(reused._solvers) == {1, 2, 4, 5}  # one solver per contact count
    assert all(s.is_data_update_allowed() for s in reused._solvers.values())
    assert not fresh._solvers


def test_presolve_with_reuse_is_refused():
    with pytest.raises(ValueError, match="presolve"):
        SocpAllocator(settings={"presolve_enable": True})
    with pytest.raises(ValueError, match="unknown Clarabel setting"):
        SocpAllocator(settings={"no_such_setting": 1})


# ---- failures -------------------------------------------------------------------------------


def infeasible_problem():
    p = four_finger_problem(1.0, 0.5)
    return AllocationProblem(p.bases, p.mu, p.gravity_support, p.f_prev, [0, 3.0, 0, 0], 2.5)


@pytest.mark.parametrize("allocator", [SocpAllocator(), PyramidAllocator()], ids=["socp", "pyr"])
def test_infeasible_problem_raises_with_problem_and_replays(allocator, tmp_path):
    bad = infeasible_problem()
    with pytest.raises(AllocationError) as info:
        allocator.solve(bad)
    err = info.value
    assert err.problem == bad
    assert "Infeasible" in err.status
    for name in ("bad.json", "bad.npz"):
        path = err.save(tmp_path / name)
        loaded = AllocationProblem.load(path)
        assert loaded == bad
        assert isinstance(loaded.mu, float) and loaded.bases.shape == (4, 3, 3)
        with pytest.raises(AllocationError):
            allocator.solve(loaded)
    # the allocator is still healthy afterwards
    good = four_finger_problem(1.0, 0.5)
    np.testing.assert_allclose(
        allocator.solve(good).forces_local,
        SocpAllocator(reuse=False).solve(good).forces_local,
        atol=2e-4,
    )


@pytest.mark.parametrize("allocator", [SocpAllocator(), PyramidAllocator()], ids=["socp", "pyr"])
def test_per_contact_caps_keep_the_solvers_status_in_the_error(allocator):
    """The improved method caps each contact on its own (gamma_up an array): a failed solve
    still reports the solver's status and the caps, not a formatting error."""
    p = infeasible_problem()
    caps = AllocationProblem(p.bases, p.mu, p.gravity_support, p.f_prev, p.gamma_low,
                             np.array([2.5, 2.0, 1.5, 1.0]))
    with pytest.raises(AllocationError) as info:
        allocator.solve(caps)
    assert "Infeasible" in info.value.status
    assert "gamma_up=2.5 (max of 4) N" in str(info.value)


def test_iteration_limit_raises_allocation_error():
    allocator = SocpAllocator(settings={"max_iter": 1})
    with pytest.raises(AllocationError) as info:
        allocator.solve(four_finger_problem(1.0, 0.5))
    assert info.value.status == "MaxIterations"
    assert "MaxIterations" in str(info.value)


def test_save_load_roundtrip_exact(tmp_path):
    rng = np.random.default_rng(0)
    p = random_problem(rng, 3)
    for name in ("p.json", "p.npz", "p_noext"):
        path = p.save(tmp_path / name)
        assert AllocationProblem.load(path) == p
    other = random_problem(rng, 3)
    assert other != p


def test_solution_from_forces_derives_fields():
    p = four_finger_problem(1.0, 0.5)
    f = np.tile([1.0, 0.1, 0.2], (4, 1))
    sol = AllocationSolution.from_forces(p, f, "Solved", 3, 1e-4, 2e-4)
    np.testing.assert_allclose(sol.balance_residual, p.balance_residual(f))
    assert sol.balance_residual_norm == pytest.approx(np.linalg.norm(p.balance_residual(f)))
    assert sol.objective == pytest.approx(p.objective(f))
    assert sol.total_time_s == pytest.approx(3e-4)


def test_unknown_qp_backend_lists_available():
    with pytest.raises(ValueError, match="available"):
        PyramidAllocator(solver="no_such_solver")
    with pytest.raises(ValueError):
        PyramidAllocator(k=2)


# ---- adaptive lower bounds ------------------------------------------------------------------


def test_tighten_lower_bounds():
    ft = np.array([0.0, 0.2, -0.3, 5.0, np.nan])
    gl = tighten_lower_bounds(ft, mu=0.5, gamma_up=2.5, gamma_low_base=0.1, margin=0.05)
    np.testing.assert_allclose(gl, [0.1, 0.4, 0.6, 2.45, 0.1])
    # the tightened problem stays feasible even when the measurement asks too much
    p = AllocationProblem(np.tile(np.eye(3), (5, 1, 1)), 0.5, [0, 0, 1], np.zeros((5, 3)), gl)
    assert SocpAllocator().solve(p).status == "Solved"
    with pytest.raises(ValueError, match="mu"):
        tighten_lower_bounds([0.1], mu=0.0, gamma_up=2.5)
    with pytest.raises(ValueError, match="margin"):
        tighten_lower_bounds([0.1], mu=0.5, gamma_up=2.5, margin=3.0)


# ---- moment balance (the improved method's addition) -------------------------------------


def off_centre_pinch(torque_weight):
    """A thumb at +y pushing -y, two fingers at -y 4 cm apart along x pushing +y; the load
    (1 N) acts 3 cm off the contacts' centroid along x, so the grasp must supply a torque
    about the pinch's normal axis (y): T = r x S with r = (0.03, 0, 0), S = (0, 0, 1)."""
    pos = np.array([[0.0, 0.02, 0.0], [-0.02, -0.02, 0.0], [0.02, -0.02, 0.0]])
    normals = [[0, -1, 0], [0, 1, 0], [0, 1, 0]]
    bases = np.array([basis(n) for n in normals])
    support = np.array([0.0, 0.0, 1.0])
    arms = pos - pos.mean(axis=0)
    torque = np.cross([0.03, 0.0, 0.0], support)
    return AllocationProblem(
        bases, 0.8, support, np.zeros((3, 3)), 0.0, 2.5, 0.0, 0.01,
        torque_arms=arms, torque_support=torque, torque_weight=torque_weight,
    )


@pytest.mark.parametrize("name", ["socp", "pyramid"])
def test_moment_balance_loads_the_far_finger(name, request):
    allocator = request.getfixturevalue(name)
    plain = allocator.solve(off_centre_pinch(0.0))
    balanced = allocator.solve(off_centre_pinch(400.0))
    p = off_centre_pinch(400.0)
    # the torque-blind split leaves the torque unsupplied; the balanced one supplies it
    missing = np.linalg.norm(p.torque_residual(plain.forces_local))
    assert missing > 0.02
    assert np.linalg.norm(p.torque_residual(balanced.forces_local)) < 0.25 * missing
    # the finger on the load's side (+x) carries more of the weight, and is squeezed harder
    assert balanced.forces_world[2, 2] > balanced.forces_world[1, 2] + 0.2
    assert balanced.normal_forces[2] > balanced.normal_forces[1]
    assert np.all(p.cone_violation(balanced.forces_local) <= CONE_TOL)


def test_moment_balance_off_is_the_papers_problem(socp):
    p = off_centre_pinch(0.0)
    paper = AllocationProblem(p.bases, p.mu, p.gravity_support, p.f_prev, p.gamma_low,
                              p.gamma_up, p.beta1, p.beta2)
    np.testing.assert_array_equal(socp.solve(p).forces_local, socp.solve(paper).forces_local)
    H, g, c = p.quadratic()
    H0, g0, c0 = paper.quadratic()
    np.testing.assert_array_equal(H, H0)
    np.testing.assert_array_equal(g, g0)


def test_moment_balance_round_trip_and_old_files(tmp_path):
    p = off_centre_pinch(400.0)
    assert AllocationProblem.load(p.save(tmp_path / "m.json")) == p
    old = {k: v for k, v in p.to_dict().items() if not k.startswith("torque")}
    assert AllocationProblem.from_dict(old).torque_weight == 0.0
    with pytest.raises(ValueError, match="torque_weight"):
        AllocationProblem(p.bases, p.mu, p.gravity_support, p.f_prev, 0.0, torque_weight=-1.0)
