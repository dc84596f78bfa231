"""ATOMICA planner: constraints hold for all t, the CCP is monotone, anytime and robust."""

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjswarm import atomica
from mjswarm.atomica import PlanResult, ipopt, linearise, plan, problem, qp
from mjswarm.atomica import rows as separation_rows
from mjswarm.atomica.params import PlannerLimits, PlannerParams
from mjswarm.curves import bernstein
from mjswarm.curves.trajectory import Trajectory

LIM = PlannerLimits()
TOL = 1e-6
BACKENDS = pytest.mark.parametrize("backend", atomica.BACKENDS)


def assert_valid_plan(res: PlanResult, commit: Trajectory, t_s: float, neighbours, limits=LIM):
    """(a) initial state and C³ continuity, (b) v/a bounds, (c) d_min separation, (d, e) costs."""
    tr = res.trajectory
    assert tr.t_start == pytest.approx(t_s)
    # (a) initial position, velocity, acceleration equal the commit's at t_s.
    np.testing.assert_allclose(tr.sample(t_s, 2), commit.sample(t_s, 2), atol=TOL)
    # C³ continuity between segments and terminal rest, on derivative control points.
    h = tr.durations
    for r in range(4):
        d = bernstein.derivative_ctrl(tr.ctrl, r, h[:, None, None][..., 0, 0])
        if tr.n_segments > 1:
            np.testing.assert_allclose(d[1:, 0], d[:-1, -1], atol=TOL * max(1.0, h.min() ** -r))
        if r > 0:
            np.testing.assert_allclose(d[-1, -1], 0.0, atol=TOL * max(1.0, h.min() ** -r))
    # (b) velocity and acceleration bounds at dense samples.
    t = np.linspace(tr.t_start, tr.t_end, 400)
    s = tr.sample(t, 2)
    assert np.linalg.norm(s[1], axis=1).max() <= limits.v_max * (1 + TOL)
    assert np.linalg.norm(s[2], axis=1).max() <= limits.a_max * (1 + TOL)
    # (c) separation over the horizon and the hover extension (own plan spliced on the commit).
    own = commit.splice(tr, t_s)
    t_end = max([tr.t_end] + [nb.t_end for nb in neighbours]) + 0.5
    t = np.linspace(t_s, t_end, 1500)
    p = own.sample(t, 0)[0]
    for nb in neighbours:
        dist = np.linalg.norm(p - nb.sample(t, 0)[0], axis=1)
        assert dist.min() >= limits.d_min - TOL, f"separation {dist.min():.6f} < d_min"
    # (d) never rising, (e) never worse than the guess; the reported cost is the plan's.
    costs = np.array(res.costs)
    assert np.all(np.diff(costs) <= 0.0)
    assert costs[-1] <= costs[0]
    assert len(costs) == res.iterations_accepted + 1


def moving_neighbours(rng, own_start, count, t0_own):
    """Neighbours on their own random grids, planned against the own hover (so all separated)."""
    obstacles = [Trajectory.hover(own_start, t0_own, 3.0)]
    out = []
    for _ in range(count):
        while True:
            start = own_start + rng.uniform(-2.5, 2.5, 3) * [1, 1, 0.3]
            if min(np.linalg.norm(start - o.final_position) for o in obstacles) > LIM.d_min + 0.3:
                break
        goal = own_start + rng.uniform(-2.5, 2.5, 3) * [1, 1, 0.3]
        p = PlannerParams(int(rng.integers(2, 8)), float(rng.uniform(0.3, 2.0)), 0.1)
        t0 = t0_own + float(rng.uniform(-0.3, 0.3))
        c = Trajectory.hover(start, t0, 1.0)
        res = plan(c, t0, goal, obstacles, p, max_iterations=3)
        tr = c.splice(res.trajectory, t0)
        obstacles.append(tr)
        out.append(tr)
    return out


@BACKENDS
@settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_nb=st.integers(0, 3),
    m=st.integers(2, 7),
    horizon=st.floats(0.3, 2.0),
)
def test_plans_satisfy_every_constraint_for_random_scenes(backend, seed, n_nb, m, horizon):
    rng = np.random.default_rng(seed)
    start = rng.uniform(-1, 1, 3)
    neighbours = moving_neighbours(rng, start, n_nb, 0.0)
    goal = start + rng.uniform(-4, 4, 3)
    params = PlannerParams(m, horizon, 0.1)
    commit = Trajectory.hover(start, 0.0, 1.0)
    res = plan(commit, 0.0, goal, neighbours, params, max_iterations=4, backend=backend)
    assert_valid_plan(res, commit, 0.0, neighbours)
    # A random feasible *moving* commit: replan one knot later from the spliced commit.
    commit2 = commit.splice(res.trajectory, 0.0)
    t_s = params.h
    res2 = plan(commit2, t_s, goal, neighbours, params, max_iterations=4, backend=backend)
    assert_valid_plan(res2, commit2, t_s, neighbours)
    if backend == "qp":  # a QP plan lies in the polytope: its replan needs no Ipopt iteration
        assert res2.qp_iterations == res2.iterations_run


@BACKENDS
@pytest.mark.parametrize("m", range(2, 8))
def test_every_m_with_neighbours_on_other_grids(m, backend):
    rng = np.random.default_rng(100 + m)
    start = np.array([0.0, 0.0, 1.5])
    neighbours = moving_neighbours(rng, start, 3, 0.05)
    for horizon in (0.3, 2.0):
        params = PlannerParams(m, horizon, 0.1)
        commit = Trajectory.hover(start, 0.0, 0.5)
        goal = start + [3.0, 1.0, 0.0]
        res = plan(commit, 0.0, goal, neighbours, params, max_iterations=5, backend=backend)
        assert_valid_plan(res, commit, 0.0, neighbours)
        assert res.iterations_accepted >= 1
        assert res.costs[-1] < res.costs[0]


def test_moves_towards_the_goal_in_free_space():
    commit = Trajectory.hover(np.zeros(3), 0.0)
    res = plan(commit, 0.0, np.array([4.0, 0.0, 0.0]), [], PlannerParams(4, 1.5, 0.1))
    assert res.trajectory.final_position[0] > 0.5
    assert res.status in {"converged", "budget"}


def test_tiny_budget_returns_the_guess_unchanged():
    commit = Trajectory.hover(np.array([1.0, 2.0, 3.0]), 0.0, 5.0)
    params = PlannerParams(3, 1.0, 0.01)
    res = plan(commit, params.h, np.array([4.0, 0, 0]), [], params, compute_scale=1e-9)
    assert res.status == "no_iteration_fits"
    assert res.iterations_accepted == 0 and len(res.costs) == 1
    guess = atomica.guess_ctrl(commit, params.h, params.m, params.h)
    np.testing.assert_array_equal(res.trajectory.ctrl, guess)
    np.testing.assert_array_equal(guess, np.broadcast_to([1.0, 2.0, 3.0], (3, 8, 3)))


def test_deterministic_mode_is_reproducible_bit_for_bit():
    rng = np.random.default_rng(5)
    nbs = moving_neighbours(rng, np.zeros(3), 2, 0.0)
    commit = Trajectory.hover(np.zeros(3), 0.0)
    args = (commit, 0.0, np.array([3.0, 0.0, 0.0]), nbs, PlannerParams(4, 1.2, 0.1))
    a, b = plan(*args, max_iterations=3), plan(*args, max_iterations=3)
    np.testing.assert_array_equal(a.trajectory.ctrl, b.trajectory.ctrl)
    assert a.costs == b.costs


def test_far_neighbours_are_culled():
    far = Trajectory.hover(np.array([50.0, 0, 0]), 0.0)
    res = plan(
        Trajectory.hover(np.zeros(3), 0.0),
        0.0,
        np.ones(3),
        [far],
        PlannerParams(4, 1.0, 0.1),
        max_iterations=2,
    )
    assert res.neighbours_used == 0


@BACKENDS
@pytest.mark.parametrize("offset", [0.0, 0.1])  # 0.0: exactly head-on, symmetric
def test_two_drones_swap_places_without_coming_closer_than_d_min(offset, backend):
    params = PlannerParams(4, 1.5, 0.1)
    starts = [np.array([-4.0, 0.0, 1.5]), np.array([4.0, offset, 1.5])]
    goals = [starts[1], starts[0]]
    commits = [Trajectory.hover(s, 0.0, params.T) for s in starts]
    t, h = 0.0, params.h
    closest = np.inf
    for _ in range(60):
        for i in (0, 1):
            res = plan(
                commits[i], t, goals[i], [commits[1 - i]], params, max_iterations=6, backend=backend
            )
            commits[i] = commits[i].splice(res.trajectory, t).drop_before(t - h)
        ts = np.linspace(t, t + h, 40)
        gap = np.linalg.norm(commits[0].sample(ts, 0)[0] - commits[1].sample(ts, 0)[0], axis=1)
        closest = min(closest, gap.min())
        t += h
        if all(
            np.linalg.norm(c.final_position - g) < 0.05 for c, g in zip(commits, goals, strict=True)
        ):
            break
    for c, g in zip(commits, goals, strict=True):
        assert np.linalg.norm(c.final_position - g) < 0.05
    assert closest >= LIM.d_min - TOL


def test_bad_input_raises_naming_the_argument():
    commit = Trajectory.hover(np.zeros(3), 0.0)
    params = PlannerParams(4, 1.0, 0.1)
    with pytest.raises(ValueError, match="goal"):
        plan(commit, 0.0, np.array([np.nan, 0, 0]), [], params)
    with pytest.raises(ValueError, match="limits.v_max"):
        plan(commit, 0.0, np.ones(3), [], params, PlannerLimits(v_max=0.0))
    with pytest.raises(ValueError, match="m"):
        plan(commit, 0.0, np.ones(3), [], PlannerParams(8, 1.0, 0.1))
    bad_params = object.__new__(PlannerParams)  # bypasses validation, as a careless caller might
    for k, v in {"m": 1, "T": 1.0, "delta_opt": 0.1}.items():
        object.__setattr__(bad_params, k, v)
    with pytest.raises(ValueError, match="params.m"):
        plan(commit, 0.0, np.ones(3), [], bad_params)
    ctrl = np.zeros((2, 8, 3))
    ctrl[1] += 1.0  # a 1.7 m jump at the inner knot
    with pytest.raises(ValueError, match=r"neighbours\[1\]"):
        plan(commit, 0.0, np.ones(3), [commit, Trajectory([0, 1, 2], ctrl)], params)
    with pytest.raises(ValueError, match="compute_scale"):
        plan(commit, 0.0, np.ones(3), [], params, compute_scale=-1.0)
    with pytest.raises(ValueError, match="t_s"):
        plan(commit, float("inf"), np.ones(3), [], params)
    with pytest.raises(ValueError, match="backend"):
        plan(commit, 0.0, np.ones(3), [], params, backend="osqp")


def test_solver_exception_is_caught_and_the_guess_returned(monkeypatch):
    def boom(self, warm):
        def call(**kwargs):
            raise RuntimeError("ipopt exploded")

        return call

    monkeypatch.setattr(ipopt.IpoptShape, "solver", boom)
    atomica.clear_cache()
    commit = Trajectory.hover(np.array([0.0, 1.0, 2.0]), 0.0)
    res = plan(commit, 0.0, np.ones(3), [], PlannerParams(3, 1.0, 0.1), max_iterations=3,
               backend="ipopt")  # fmt: skip
    assert res.status.startswith("solver_error") and "exploded" in res.status
    np.testing.assert_array_equal(res.trajectory.ctrl, np.broadcast_to([0.0, 1, 2], (3, 8, 3)))


def test_result_summary_is_json_serialisable():
    res = plan(
        Trajectory.hover(np.zeros(3), 0.0),
        0.0,
        np.ones(3),
        [],
        PlannerParams(2, 0.5, 0.1),
        max_iterations=2,
    )
    d = json.loads(json.dumps(res.to_dict()))
    assert d["iterations_run"] == res.iterations_run and d["status"] == res.status


def test_limits_change_the_plan():
    commit = Trajectory.hover(np.zeros(3), 0.0)
    params = PlannerParams(4, 1.5, 0.1)
    slow = replace(LIM, v_max=0.5)
    res = plan(commit, 0.0, np.array([5.0, 0, 0]), [], params, slow, max_iterations=5)
    v = res.trajectory.sample(np.linspace(0, 1.5, 200), 1)[1]
    assert np.linalg.norm(v, axis=1).max() <= 0.5 * (1 + TOL)


# --------------------------------------------------------------------------- QP backend
def test_ball_polytope_is_inscribed_and_its_loss_is_as_stated():
    normals, r = atomica.ball_polytope()
    assert normals.shape == (atomica.POLYTOPE_FACETS, 3)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    d = np.random.default_rng(0).normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    reach = r / np.max(d @ normals.T, axis=1)  # largest t with t·d in the polytope
    assert reach.max() <= 1.0 + 1e-12  # inside the unit ball (sound)
    assert reach.min() >= 1.0 - atomica.POLYTOPE_LOSS - 1e-12  # the stated worst case
    assert reach.min() < 1.0 - 0.9 * atomica.POLYTOPE_LOSS  # and it is nearly attained
    assert reach.max() > 1.0 - 0.1 * atomica.POLYTOPE_LOSS  # near the vertices: nearly full
    np.testing.assert_allclose(r / np.max(normals @ normals.T, axis=1), r)  # along the normals
    assert atomica.POLYTOPE_LOSS < 0.05


def test_working_set_solution_equals_the_full_qp(monkeypatch):
    rng = np.random.default_rng(3)
    shape, _ = atomica.BACKENDS["qp"].shape(3, ())
    n = shape.n_x
    for _ in range(5):
        q = rng.normal(size=(n, n))
        hess = q @ q.T + 0.1 * np.eye(n)
        grad = rng.normal(size=n) * 5
        a_mat = rng.normal(size=(300, n))
        x0 = np.zeros(n)  # feasible: 0 in [lba, uba]
        lba = -rng.uniform(0.1, 1.0, 300)
        uba = rng.uniform(0.1, 1.0, 300)
        scale = np.ones(300)
        blocks = [a_mat[:120], a_mat[120:]]  # the rows come in blocks, as in plan()
        ws = np.asarray(
            qp.qp_working_set(shape, hess, grad, blocks, lba, uba, x0, scale)["x"]
        ).ravel()
        monkeypatch.setattr(qp, "WS_ROUNDS", 0)  # the full QP in one solve
        full = np.asarray(
            qp.qp_working_set(shape, hess, grad, [a_mat], lba, uba, x0, scale)["x"]
        ).ravel()
        monkeypatch.undo()
        np.testing.assert_allclose(ws, full, atol=1e-7)
        val = a_mat @ ws
        assert np.all(val >= lba - 1e-9) and np.all(val <= uba + 1e-9)


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernel is compiled by numba")
def test_working_set_kernel_builds_the_rows_the_numpy_path_builds(monkeypatch):
    """Same solver inputs, so the same solutions bit for bit, with 2 blocks (kernel) or numpy."""
    rng = np.random.default_rng(4)
    shape, _ = atomica.BACKENDS["qp"].shape(3, ())
    n = shape.n_x
    seen: list[tuple[bytes, ...]] = []
    orig_solver = shape.solver

    def solver(rows):
        def call(**kw):
            seen.append(tuple(np.ascontiguousarray(kw[k]).tobytes() for k in ("a", "lba", "uba")))
            return orig_solver(rows)(**kw)

        return call

    monkeypatch.setattr(shape, "solver", solver)
    for trial in range(6):
        q = rng.normal(size=(n, n))
        hess, grad = q @ q.T + 0.1 * np.eye(n), rng.normal(size=n) * 5
        a_mat = rng.normal(size=(300, n))
        lba, uba = -rng.uniform(0.1, 1.0, 300), rng.uniform(0.1, 1.0, 300)
        cut = (0, 120, 300)[trial % 3]  # an empty block either side, or rows in both
        blocks = [a_mat[:cut], a_mat[cut:]]
        got = []
        for numba_on in (True, False):
            monkeypatch.setattr(bernstein, "HAVE_NUMBA", numba_on)
            seen.clear()
            x = qp.qp_working_set(shape, hess, grad, blocks, lba, uba, np.zeros(n), np.ones(300))
            got.append((np.asarray(x["x"]).tobytes(), list(seen)))
        assert got[0] == got[1] and got[0][1]


def test_qp_plans_respect_the_true_balls_and_d_min_when_they_bind():
    """Far goal, strong pull: speed and acceleration limits bind; the QP stays inside them."""
    rng = np.random.default_rng(11)
    start = np.array([0.0, 0.0, 1.5])
    nbs = moving_neighbours(rng, start, 3, 0.0)
    lim = replace(LIM, rho=200.0)
    params = PlannerParams(4, 1.5, 0.1)
    commit = Trajectory.hover(start, 0.0, 1.0)
    goal = start + np.array([6.0, 4.0, 1.0])
    t_s = 0.0
    for _ in range(4):
        res = plan(commit, t_s, goal, nbs, params, lim, max_iterations=10, backend="qp")
        assert_valid_plan(res, commit, t_s, nbs, lim)
        assert res.qp_iterations == res.iterations_run and res.iterations_accepted >= 1
        commit = commit.splice(res.trajectory, t_s)
        t_s += params.h
    v = commit.sample(np.linspace(0.0, t_s, 300), 1)[1]
    speed = np.linalg.norm(v, axis=1).max()
    assert speed <= lim.v_max * (1 + TOL)
    assert speed >= (1.0 - atomica.POLYTOPE_LOSS) * lim.v_max * 0.98  # the polytope binds


@BACKENDS
def test_cost_never_rises_over_replans(backend):
    rng = np.random.default_rng(21)
    start = np.zeros(3)
    nbs = moving_neighbours(rng, start, 4, 0.0)
    params = PlannerParams(5, 1.2, 0.1)
    commit = Trajectory.hover(start, 0.0, 1.0)
    goal = np.array([3.0, -2.0, 0.5])
    t_s = 0.0
    for _ in range(5):
        res = plan(commit, t_s, goal, nbs, params, max_iterations=8, backend=backend)
        costs = np.array(res.costs)
        assert np.all(np.diff(costs) <= 0.0) and costs[-1] <= costs[0]
        cost = problem.cost(res.trajectory.ctrl, goal, LIM, atomica.snap_weight(params.m))
        assert cost == pytest.approx(costs[-1], rel=1e-12)  # the true cost, not the majoriser
        commit = commit.splice(res.trajectory, t_s)
        t_s += params.h


def test_qp_backend_uses_ipopt_for_a_commit_outside_the_polytope():
    start = np.zeros(3)
    params = PlannerParams(4, 1.5, 0.1)
    goal = np.array([8.0, 3.0, 0.0])
    commit = Trajectory.hover(start, 0.0, 1.0)
    first = plan(commit, 0.0, goal, [], params, replace(LIM, rho=200.0), max_iterations=6,
                 backend="ipopt")  # fmt: skip
    commit = commit.splice(first.trajectory, 0.0)  # Ipopt plan: touches the balls
    res = plan(commit, params.h, goal, [], params, max_iterations=3, backend="qp")
    assert res.qp_iterations < res.iterations_run and res.iterations_accepted >= 1
    assert_valid_plan(res, commit, params.h, [])


def test_qp_solver_exception_is_caught_and_the_guess_returned(monkeypatch):
    def boom(self, rows):
        def call(**kwargs):
            raise RuntimeError("qp exploded")

        return call

    monkeypatch.setattr(qp.QPShape, "solver", boom)
    atomica.clear_cache()
    commit = Trajectory.hover(np.array([0.0, 1.0, 2.0]), 0.0)
    params = PlannerParams(3, 1.0, 0.1)
    res = plan(commit, 0.0, np.ones(3), [], params, max_iterations=3, backend="qp")
    assert res.status.startswith("solver_error") and "exploded" in res.status
    np.testing.assert_array_equal(res.trajectory.ctrl, np.broadcast_to([0.0, 1, 2], (3, 8, 3)))
    assert res.to_dict()["backend"] == "qp"


def test_qp_deterministic_mode_is_reproducible_and_budget_mode_runs():
    rng = np.random.default_rng(5)
    nbs = moving_neighbours(rng, np.zeros(3), 2, 0.0)
    commit = Trajectory.hover(np.zeros(3), 0.0)
    args = (commit, 0.0, np.array([3.0, 0.0, 0.0]), nbs, PlannerParams(4, 1.2, 0.1))
    a = plan(*args, max_iterations=3, backend="qp")
    b = plan(*args, max_iterations=3, backend="qp")
    np.testing.assert_array_equal(a.trajectory.ctrl, b.trajectory.ctrl)
    tiny = plan(*args, compute_scale=1e-9, backend="qp")
    assert tiny.status == "no_iteration_fits"
    timed = plan(*args, backend="qp")
    assert timed.status in {"converged", "budget"} and timed.iterations_accepted >= 1


def test_structured_qp_row_values_match_the_dense_rows(monkeypatch):
    orig = qp.qp_working_set
    rng = np.random.default_rng(8)
    checked = []

    def check(qshape, hess, grad, blocks, lba, uba, x0, row_scale, values=None, work=None):
        x = rng.normal(size=x0.size)
        a_mat = np.concatenate(blocks)
        np.testing.assert_allclose(values(x), a_mat @ x, rtol=1e-12, atol=1e-12)
        checked.append(a_mat.shape[0])
        return orig(qshape, hess, grad, blocks, lba, uba, x0, row_scale, values, work)

    monkeypatch.setattr(qp, "qp_working_set", check)
    start = np.zeros(3)
    nbs = moving_neighbours(rng, start, 2, 0.0)
    for m in (2, 7):
        commit = Trajectory.hover(start, 0.0, 1.0)
        params = PlannerParams(m, 1.0, 0.1)
        plan(commit, 0.0, np.array([2.0, 1, 0]), nbs, params, max_iterations=2, backend="qp")
    assert len(checked) >= 2


@BACKENDS
def test_ellipsoidal_separation_keeps_the_taller_shape_for_all_t(backend):
    """vertical_ratio k: ‖(dx, dy, dz/k)‖ >= d_min, so a drone passing below keeps k·d_min."""
    lim = replace(LIM, vertical_ratio=2.5)
    start, goal = np.array([-1.5, 0.0, 1.0]), np.array([1.5, 0.0, 1.0])
    above = Trajectory.hover(np.array([0.0, 0.0, 1.6]), 0.0, 6.0)  # 0.6 m above the straight path
    commit = Trajectory.hover(start, 0.0, 1.0)
    params = PlannerParams(4, 2.0, 0.1)
    t_s = 0.0
    for _ in range(6):
        res = plan(commit, t_s, goal, [above], params, lim, max_iterations=6, backend=backend)
        commit = commit.splice(res.trajectory, t_s)
        t_s += params.h
    t = np.linspace(0.0, commit.t_end + 0.5, 3000)
    rel = commit.sample(t, 0)[0] - above.sample(t, 0)[0]
    scaled = np.linalg.norm(rel * lim.separation_scale, axis=1)
    assert scaled.min() >= lim.d_min - TOL
    # The straight path (0.6 m below, enough for the sphere) violates the shape: it steered clear.
    assert np.linalg.norm(rel, axis=1).min() > 0.62
    assert commit.sample(commit.t_end, 0)[0][0] > 0.0  # and it still went past


@pytest.mark.parametrize("m", range(1, 11))
def test_compiled_facet_values_give_the_einsum_bits(m):
    """poly_values of a column-major iterate (the kernel) equals np.einsum's, bit for bit."""
    shape = qp.QPShape(m, ())
    rng = np.random.default_rng(m)
    for scale in (1e-4, 1.0, 1e3):
        x = (scale * rng.normal(size=3 * shape.nz)).reshape(shape.nz, 3, order="F")
        want = np.einsum("ri,id,fd->rf", shape.d_va, x, qp.POLY_N)
        assert np.array_equal(shape.poly_values(x), want)
        c_order = np.ascontiguousarray(x)  # the other layout, which einsum sums in another order
        assert np.array_equal(
            shape.poly_values(c_order), np.einsum("ri,id,fd->rf", shape.d_va, c_order, qp.POLY_N)
        )
        x_init = scale * rng.normal(size=(3, 3))  # the fixed initial points, row-major
        want = np.einsum("ri,id,fd->rf", shape.e_va, x_init, qp.POLY_N)
        assert np.array_equal(shape.poly_offsets(x_init), want)
        strided = rng.normal(size=(2 * shape.nz, 3))[::2]  # neither layout: einsum itself
        want = np.einsum("ri,id,fd->rf", shape.d_va, strided, qp.POLY_N)
        assert np.array_equal(shape.poly_values(strided), want)


def test_compiled_va_check_decides_as_the_numpy_norms(monkeypatch):
    """va_ok's kernel against its numpy path; the norm test exact at the limit and one ulp off."""
    rng = np.random.default_rng(4)
    cases = []
    for _ in range(300):
        m, h, r = int(rng.integers(1, 9)), float(rng.uniform(0.1, 1.0)), int(rng.integers(1, 3))
        ctrl = rng.normal(size=(m, 8, 3)) * 0.05
        norm = np.max(np.linalg.norm(bernstein.derivative_ctrl(ctrl, r, h), axis=-1))
        scale = float(7 * (6 if r == 2 else 1) * np.asarray(h) ** (-r))
        for limit in (norm, np.nextafter(norm, 0.0), np.nextafter(norm, np.inf)):
            want = bool(norm <= limit)
            assert problem._within(ctrl, bernstein.difference_matrix(7, r), scale, limit) == want
        v = np.max(np.linalg.norm(bernstein.derivative_ctrl(ctrl, 1, h), axis=-1))
        a = np.max(np.linalg.norm(bernstein.derivative_ctrl(ctrl, 2, h), axis=-1))
        limits = PlannerLimits(v_max=float(v * rng.choice([0.9, 1.1])),
                               a_max=float(a * rng.choice([0.9, 1.1])))  # fmt: skip
        cases.append((ctrl, h, limits, problem.va_ok(ctrl, h, limits)))
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    decided = [problem.va_ok(ctrl, h, limits) for ctrl, h, limits, _ in cases]
    assert decided == [got for *_, got in cases]
    assert 0 < sum(decided) < len(decided)  # both answers occur


def test_compiled_interval_layout_gives_the_numpy_values():
    """The neighbour's common breaks and the own pieces on them, compiled against numpy."""
    rng = np.random.default_rng(6)
    for trial in range(500):
        m, h, t_s = int(rng.integers(1, 9)), float(rng.uniform(0.1, 1)), float(rng.uniform(0, 30))
        own = t_s + h * np.arange(m + 1)
        nb = np.sort(rng.uniform(t_s - 2, t_s + m * h + 2, int(rng.integers(2, 9))))
        if trial % 3 == 0:  # knots on, or within rounding of, the own grid
            near = own[rng.integers(0, m + 1, 2)] + rng.choice([0.0, 1e-8, -1e-10], 2)
            nb = np.unique(np.concatenate((nb, near)))
        t_hi = max(own[-1], nb[-1])
        ks = linearise._common_breaks(own, nb, t_s, t_hi)
        assert ks.tobytes() == linearise._common_breaks_np(own, nb, t_s, t_hi).tobytes()
        got, want = linearise._own_pieces(ks, t_s, h, m), linearise._own_pieces_np(ks, t_s, h, m)
        assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want, strict=True))


def test_compiled_linearisation_gives_the_numpy_paths_bits(monkeypatch):
    """linearise and separation compiled against their numpy paths: scaled or not, near-vertical
    normals (the sidestep's other branch) and hulls around the origin included."""
    from types import SimpleNamespace

    rng = np.random.default_rng(8)
    cases = []
    for trial in range(200):
        m, q = int(rng.integers(1, 6)), int(rng.integers(1, 30))
        ctrl = rng.normal(size=(m, 8, 3))
        seg = rng.integers(0, m, q)
        u0 = rng.random(q)
        rmat = bernstein.restriction_matrices(7, u0, np.minimum(1.0, u0 + rng.random(q)))
        own = np.einsum("qij,qjd->qid", rmat, ctrl[seg])
        offset = rng.normal(size=(q, 1, 3))
        if trial % 3 == 0:
            offset[:, :, :2] *= 1e-3  # one above the other
        nb = own + offset + 0.05 * rng.normal(size=(q, 8, 3))
        if trial % 7 == 0:
            nb[0] = own[0]  # the origin in a hull
        iv = SimpleNamespace(rmat=rmat, seg=seg, nb_ctrl=nb)
        scale = None if trial % 2 else np.array([1.0, 1.0, 1.5])
        d_min = float(rng.uniform(0.1, 1.0))
        a_dir, rhs = linearise.linearise(ctrl, iv, d_min, scale)
        cases.append((ctrl, iv, d_min, scale, a_dir, rhs, linearise.separation(ctrl, iv, a_dir)))
    monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
    for ctrl, iv, d_min, scale, a_dir, rhs, sep in cases:
        want_dir, want_rhs = linearise.linearise(ctrl, iv, d_min, scale)
        assert a_dir.tobytes() == want_dir.tobytes() and rhs.tobytes() == want_rhs.tobytes()
        assert sep.tobytes() == linearise.separation(ctrl, iv, want_dir).tobytes()


def test_working_set_row_tests_match_their_numpy_expressions():
    """The compiled tight-row and violated-row tests against numpy's, infinite bounds and NaN."""
    rng = np.random.default_rng(10)
    for _ in range(300):
        n = int(rng.integers(1, 200))
        val, scale = rng.normal(size=n), rng.uniform(0.1, 2.0, n)
        lba = np.where(rng.random(n) < 0.5, -np.inf, val - rng.uniform(-0.05, 0.3, n))
        uba = np.where(rng.random(n) < 0.5, np.inf, val + rng.uniform(-0.05, 0.3, n))
        val[rng.random(n) < 0.02] = np.nan
        keep = np.empty(n, dtype=bool)
        qp._tight_rows(val, lba, uba, scale, keep)
        assert np.array_equal(keep, np.minimum(val - lba, uba - val) <= qp.KEEP_SLACK * scale)
        before = rng.random(n) < 0.3
        keep = before.copy()
        viol = np.maximum(lba - val, val - uba) > qp.WS_TOL * scale
        assert qp._add_violated(val, lba, uba, scale, keep) == bool(np.any(viol & ~before))
        assert np.array_equal(keep, before | viol)


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernel is compiled by numba")
def test_compiled_snap_energy_sums_as_the_einsum_does(monkeypatch):
    """The plan cost's kernel gives np.einsum's bits for C-ordered control points of any m."""
    rng = np.random.default_rng(21)
    goal, limits = np.array([3.0, -1.0, 1.5]), PlannerLimits()
    for trial in range(600):
        m = int(rng.integers(1, 11))
        ctrl = rng.normal(size=(m, 8, 3)) * 10 ** rng.uniform(-3, 2)
        if trial % 2:
            ctrl = np.cumsum(ctrl, axis=1)  # smooth-ish curves, like plans: cancelling terms
        want = float(np.einsum("sid,ij,sjd->", ctrl, problem.SNAP_H, ctrl))
        assert problem._snap_energy(ctrl, problem.SNAP_H) == want
        fortran = np.asfortranarray(ctrl)  # einsum sums this layout in another order
        fast = [problem.cost(c, goal, limits, 0.7) for c in (ctrl, fortran)]
        monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
        assert [problem.cost(c, goal, limits, 0.7) for c in (ctrl, fortran)] == fast
        monkeypatch.undo()


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernels are compiled by numba")
def test_separation_row_kernels_give_the_einsum_rows_and_bounds_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(9)
    for trial in range(300):
        q, nz = int(rng.integers(1, 9)), int(rng.integers(3, 40))
        rows = object.__new__(separation_rows.SeparationRows)
        rows.q_lin = rng.normal(size=(q, 8, nz))
        rows.q_off = rng.normal(size=(q, 8, 3)) * 10 ** rng.uniform(-2, 2)
        rows.nb_rel = rng.normal(size=(q, 8, 3)) * 10 ** rng.uniform(-2, 2)
        rows.length = float(rng.uniform(0.5, 20.0))
        a_dir = rng.normal(size=(q, 3))
        a_dir /= np.linalg.norm(a_dir, axis=1)[:, None]
        rhs = rng.uniform(0.0, 1.0, q)
        if trial % 10 == 0:
            a_dir[0, 1] = np.nan
        got = rows.matrix(a_dir).tobytes(), rows.bounds(a_dir, rhs).tobytes()
        monkeypatch.setattr(bernstein, "HAVE_NUMBA", False)
        assert (rows.matrix(a_dir).tobytes(), rows.bounds(a_dir, rhs).tobytes()) == got
        monkeypatch.undo()


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernel is compiled by numba")
def test_separation_row_values_kernel_sums_as_the_two_einsums_do():
    """Contractions of every length nz (the 8-wide blocks and each tail) give einsum's bits."""
    rng = np.random.default_rng(13)
    for _ in range(400):
        q, nz = int(rng.integers(1, 7)), int(rng.integers(1, 45))
        q_lin = rng.normal(size=(q, 8, nz)) * 10 ** rng.uniform(-2, 2, size=(q, 8, nz))
        zz = rng.normal(size=3 * nz).reshape(nz, 3, order="F")
        a_dir = rng.normal(size=(q, 3))
        want = np.einsum("qkd,qd->qk", np.einsum("qkn,nd->qkd", q_lin, zz), a_dir).ravel()
        out = np.empty(8 * q)
        qp._separation_values(q_lin, zz, a_dir, out)
        assert out.tobytes() == want.tobytes(), (q, nz)


def test_dense_vector_keeps_every_element_of_a_solver_output():
    import casadi as ca

    sparse = ca.DM(ca.Sparsity.triplet(5, 1, [0, 3], [0, 0]), [1.5, -2.0])  # structural zeros
    for value in (sparse, ca.DM([np.nan, -0.0, np.inf, 1e-300])):
        assert qp.dense_vector(value).tobytes() == np.asarray(value).ravel().tobytes()


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernel is compiled by numba")
def test_restricted_separation_rows_kernel_sums_as_the_einsums_do():
    rng = np.random.default_rng(23)
    for _ in range(300):
        q, nz, p = int(rng.integers(1, 6)), int(rng.integers(2, 40)), int(rng.integers(1, 5))
        rmat = rng.normal(size=(q, 8, 8))
        a_seg = rng.normal(size=(q, 8, nz)) * 10 ** rng.uniform(-2, 2, (q, 8, nz))
        f_seg = rng.normal(size=(q, 8, p))
        x_init = rng.normal(size=(p, 3)) * 10 ** rng.uniform(-2, 2, (p, 3))
        q_lin, q_off = np.empty((q, 8, nz)), np.empty((q, 8, 3))
        separation_rows._restricted_rows(rmat, a_seg, f_seg, x_init, q_lin, q_off)
        assert q_lin.tobytes() == np.einsum("qij,qjn->qin", rmat, a_seg).tobytes()
        assert q_off.tobytes() == np.einsum("qij,qjp,pd->qid", rmat, f_seg, x_init).tobytes()


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernels are compiled by numba")
def test_qp_input_kernels_build_the_numpy_hessian_bounds_and_polytope_test():
    """Bit for bit, the signed zeros of the Hessian's off-diagonal blocks included."""
    rng = np.random.default_rng(29)
    for trial in range(200):
        nz, rows = int(rng.integers(2, 30)), int(rng.integers(1, 40))
        q_snap, outer = rng.normal(size=(nz, nz)), rng.normal(size=(nz, nz))
        k, c_snap, w = (float(x) for x in rng.uniform(0.1, 3.0, 3))
        hz = k * (c_snap * q_snap + w * outer)
        want = np.multiply(qp._EYE3[:, None, :, None], hz[None, :, None, :]).reshape(3 * nz, -1)
        got = np.full((3 * nz, 3 * nz), np.nan)
        qp._block_hessian(k, c_snap, q_snap, w, outer, got)
        assert got.tobytes() == want.tobytes()
        b_poly = np.broadcast_to(rng.uniform(0.5, 2.0, rows)[:, None], (rows, qp.POLYTOPE_FACETS))
        off = rng.normal(size=b_poly.shape)
        cur = b_poly - off + rng.normal(size=b_poly.shape) * (0.5 if trial % 2 else 1e-9)
        uba = np.full(b_poly.size + 5, 7.0)
        qp._poly_upper(b_poly, 1.0 - qp.POLY_SHRINK, cur, off, uba)
        want_uba = (np.maximum(b_poly * (1.0 - qp.POLY_SHRINK), cur + off) - off).ravel()
        assert uba[: b_poly.size].tobytes() == want_uba.tobytes()
        assert np.all(uba[b_poly.size :] == 7.0)  # the separation rows' bounds are left alone
        inside = bool(np.all(cur + off <= b_poly * (1.0 + qp.POLY_TOL)))
        assert qp._within_polytope(cur, off, b_poly, 1.0 + qp.POLY_TOL) == inside
