"""Cost terms and parameterisations: hand-computed values of Eq. (20)-(21) and the extras."""

import math

import numpy as np
import pytest

from toolkit.collision import ScdConfig, detect
from toolkit.cost import (
    AvoidanceProblem,
    CostConfig,
    CostContext,
    DecisionConfig,
    NumpyBatch,
    Weights,
    attraction_vector,
    build_problem,
    cost_preset,
    penalty,
)
from toolkit.ops import NUMPY
from toolkit.vehicle import VehicleParams, VehicleState, rollout

# Fast lags so that a held command gives an (almost) straight, constant-speed path is NOT
# assumed anywhere: predicted positions always come from rollout().
PARAMS = VehicleParams(max_yaw_rate=2.0, max_speed=2.0)
DT, N = 0.5, 3


def make_ctx(**kw):
    """A hand-built context: AUV at the origin heading east at 1 m/s, one zone at (3, 4)."""
    cx = np.full((1, N), 3.0)
    cy = np.full((1, N), 4.0)
    base = dict(
        m=1,
        n=N,
        dt=DT,
        params=PARAMS,
        substeps=1,
        x0=0.0,
        y0=0.0,
        psi0=0.0,
        v0=1.0,
        centre_x=cx,
        centre_y=cy,
        rel_x=cx.copy(),
        rel_y=cy.copy(),
        d1=np.full((1, N), 5.0),
        radius=np.array([[2.0, 6.0, 9.0]]),
        mask=None,
        target_xn=10.0,
        target_yn=0.0,
        fov_centre=0.0,
        fov_half=0.5,
        f_att=np.array([[0.0, 1.0]]),
        f_rep=np.array([[1.0, 0.0]]),
        flagged=np.array([True]),
        obs_xn=np.array([[3.0]]),
        obs_yn=np.array([[4.0]]),
        obs_vxn=np.array([[0.0]]),
        obs_vyn=np.array([[0.0]]),
        approach_radius=np.array([[2.0]]),
        approach_horizon=5.0,
    )
    base.update(kw)
    return CostContext(**base)


def only(term, **cfg):
    weights = {k: 0.0 for k in ("risk", "heading", "speed", "goal", "fov", "approach")}
    weights[term] = 1.0
    return CostConfig(weights=Weights(**weights), **cfg)


def direct(ctx, cost, x):
    return AvoidanceProblem(ctx, cost, DecisionConfig(kind="direct")).evaluate(np.atleast_2d(x))


def _auv_path(psi_c, v_c, ctx):
    px, py, _, _ = rollout(
        NUMPY, ctx.x0, ctx.y0, ctx.psi0, ctx.v0, psi_c, v_c, dt=DT, n_steps=N, params=PARAMS
    )
    return np.stack([px, py], axis=-1)


# --- penalties ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "x", "expect"),
    [
        ("abs", -2.0, 2.0),
        ("smooth-abs", -2.0, math.sqrt(4.0 + 0.01) - 0.1),
        ("smooth-abs", 0.0, 0.0),
        ("hinge", -2.0, 0.0),
        ("hinge", 3.0, 3.0),
        ("smooth-hinge", 3.0, math.log1p(math.exp(6.0)) / 2.0),
        ("smooth-hinge", -3.0, math.log1p(math.exp(-6.0)) / 2.0),
        ("smooth-hinge", 500.0, 500.0),  # no overflow
    ],
)
def test_penalty_values(kind, x, expect):
    assert float(penalty(NUMPY, kind, np.array(x), eps=0.1, beta=2.0)) == pytest.approx(
        expect, rel=1e-13
    )


def test_penalty_rejects_unknown_kind():
    with pytest.raises(ValueError, match="kind"):
        penalty(NUMPY, "square", np.array(1.0), eps=0.1, beta=1.0)


# --- Eq. (21) clearance and the risk term -----------------------------------------------------


def test_paper_clearance_is_d_plus_d1_plus_d2():
    ctx = make_ctx()
    psi_c, v_c = 0.3, 1.2
    p = _auv_path(psi_c, v_c, ctx)
    d = abs(math.cos(psi_c) * 4.0 - math.sin(psi_c) * 3.0)  # zone (3, 4) to the heading line
    d1 = 5.0
    d2 = np.hypot(3.0 - p[:, 0], 4.0 - p[:, 1])
    expect = np.abs(ctx.radius[0] - (d + d1 + d2)).sum()
    got = direct(ctx, only("risk", phi="abs", clearance="paper", radius="risk"), [psi_c, v_c])
    assert got[0] == pytest.approx(expect, rel=1e-13)


def test_predicted_clearance_hinge_counts_only_intrusion():
    ctx = make_ctx()
    psi_c, v_c = 0.0, 1.0
    p = _auv_path(psi_c, v_c, ctx)
    d2 = np.hypot(3.0 - p[:, 0], 4.0 - p[:, 1])
    expect = np.maximum(ctx.radius[0] - d2, 0.0).sum()
    got = direct(ctx, only("risk", phi="hinge", clearance="predicted"), [psi_c, v_c])
    assert got[0] == pytest.approx(expect, rel=1e-13)
    assert 0 < expect < np.abs(ctx.radius[0] - d2).sum()  # step 1 is outside its zone


def test_mask_limits_the_risk_sum():
    mask = np.array([[0.0, 1.0, 0.0]])
    ctx = make_ctx(mask=mask)
    p = _auv_path(0.0, 1.0, ctx)
    d2 = np.hypot(3.0 - p[:, 0], 4.0 - p[:, 1])
    got = direct(ctx, only("risk", phi="abs"), [0.0, 1.0])
    assert got[0] == pytest.approx(abs(6.0 - d2[1]), rel=1e-13)


def test_literal_abs_cost_rewards_approaching_a_distant_zone():
    # The reasoning of docs/scd-sapf.md: with l > R, |R - l| falls as the AUV closes in.
    ctx = make_ctx(radius=np.full((1, N), 2.0))
    paper = only("risk", phi="abs", clearance="paper")
    toward = math.atan2(4.0, 3.0)
    j_toward, j_away = direct(ctx, paper, [[toward, 1.0], [toward + math.pi, 1.0]])
    assert j_toward < j_away
    hinge = only("risk", phi="hinge", clearance="predicted")
    np.testing.assert_array_equal(direct(ctx, hinge, [[toward, 1.0], [-toward, 1.0]]), 0.0)


# --- heading, speed, goal, field of view ------------------------------------------------------


def test_heading_change_is_wrapped():
    ctx = make_ctx(psi0=3.0)
    got = direct(ctx, only("heading"), [-3.0, 1.0])
    assert got[0] == pytest.approx(2 * math.pi - 6.0, rel=1e-12)


def test_speed_change():
    assert direct(make_ctx(), only("speed"), [0.0, 1.75])[0] == pytest.approx(0.75)


def test_goal_is_the_predicted_distance_at_step_n():
    ctx = make_ctx()
    p = _auv_path(0.2, 1.5, ctx)
    got = direct(ctx, only("goal"), [0.2, 1.5])
    assert got[0] == pytest.approx(math.hypot(10.0 - p[-1, 0], p[-1, 1]), rel=1e-13)


def _closest_approach(psi_c, v_c, ctx, horizon):
    """The closest distance after step N, by a bounded scalar search (independent of the term's
    closed form): AUV and obstacle carried on at their step-N velocities."""
    from scipy.optimize import minimize_scalar

    px, py, psi, v = rollout(
        NUMPY, ctx.x0, ctx.y0, ctx.psi0, ctx.v0, psi_c, v_c, dt=DT, n_steps=N, params=PARAMS
    )
    a = np.array([px[-1], py[-1]])
    va = v[-1] * np.array([math.cos(psi[-1]), math.sin(psi[-1])])
    o = np.array([ctx.obs_xn[0, 0], ctx.obs_yn[0, 0]])
    vo = np.array([ctx.obs_vxn[0, 0], ctx.obs_vyn[0, 0]])

    def dist(t):
        return float(np.hypot(*((a + va * t) - (o + vo * t))))

    if horizon == 0.0:
        return dist(0.0)
    res = minimize_scalar(dist, bounds=(0.0, horizon), method="bounded", options={"xatol": 1e-10})
    return min(res.fun, dist(0.0), dist(horizon))


@pytest.mark.parametrize(
    ("obs", "vel", "horizon"),
    [
        ((6.0, 3.0), (0.0, -1.5), 5.0),  # crosses the AUV's course after the horizon
        ((6.0, 3.0), (0.0, 1.5), 5.0),  # moving away: the closest approach is at step N
        ((9.0, 0.5), (-1.0, 0.0), 5.0),  # head-on
        ((9.0, 0.5), (-1.0, 0.0), 0.5),  # head-on, a short look past the horizon
        ((9.0, 0.5), (-1.0, 0.0), 0.0),  # no look past the horizon: the distance at step N
        ((40.0, 0.0), (0.0, 0.0), 5.0),  # out of reach: no penalty
    ],
)
def test_approach_is_the_hinge_on_the_closest_approach_past_the_horizon(obs, vel, horizon):
    ctx = make_ctx(
        obs_xn=np.array([[obs[0]]]),
        obs_yn=np.array([[obs[1]]]),
        obs_vxn=np.array([[vel[0]]]),
        obs_vyn=np.array([[vel[1]]]),
        approach_radius=np.array([[4.0]]),
        approach_horizon=horizon,
    )
    for x in ([0.0, 1.0], [0.4, 1.6], [-0.3, 0.5]):
        expect = max(0.0, 4.0 - _closest_approach(x[0], x[1], ctx, horizon))
        assert direct(ctx, only("approach"), x)[0] == pytest.approx(expect, rel=1e-9, abs=1e-9)


def test_approach_sees_the_end_of_a_race_that_the_horizon_cuts_off():
    # An obstacle 6 m ahead-right, crossing toward the AUV's course: within the N steps it never
    # reaches the risk radius, but carried on it would pass within it; braking avoids that.
    ctx = make_ctx(
        centre_x=np.full((1, N), 40.0),
        centre_y=np.full((1, N), 40.0),
        obs_xn=np.array([[5.0]]),
        obs_yn=np.array([[4.0]]),
        obs_vxn=np.array([[0.0]]),
        obs_vyn=np.array([[-1.0]]),
        approach_radius=np.array([[1.5]]),
    )
    cfg = CostConfig(
        weights=Weights(risk=10.0, heading=0.0, speed=0.0, goal=0.0, fov=0.0, approach=1.0)
    )
    keep, brake = direct(ctx, cfg, [0.0, 1.5])[0], direct(ctx, cfg, [0.0, 0.1])[0]
    assert direct(ctx, only("risk"), [0.0, 1.5])[0] == 0.0
    assert keep > 0.0
    assert brake == 0.0
    # A zero weight removes it; the paper preset has none.
    off = CostConfig(
        weights=Weights(risk=10.0, heading=0.0, speed=0.0, goal=0.0, fov=0.0, approach=0.0)
    )
    assert direct(ctx, off, [0.0, 1.5])[0] == 0.0
    assert cost_preset("paper").weights.approach == 0.0


@pytest.mark.parametrize(("psi_c", "expect"), [(0.3, 0.0), (0.7, 0.2), (-0.9, 0.4)])
def test_fov_hinge_outside_the_eq3_window(psi_c, expect):
    got = direct(make_ctx(), only("fov"), [psi_c, 1.0])
    assert got[0] == pytest.approx(expect, abs=1e-12)


def test_paper_preset_is_the_literal_eq20():
    ctx = make_ctx(psi0=0.1, v0=0.8)
    psi_c, v_c = 0.5, 1.3
    p = _auv_path(psi_c, v_c, ctx)
    d = abs(math.cos(psi_c) * 4.0 - math.sin(psi_c) * 3.0)
    d2 = np.hypot(3.0 - p[:, 0], 4.0 - p[:, 1])
    expect = np.abs(ctx.radius[0] - (d + 5.0 + d2)).sum() + 0.4 + 0.5
    assert direct(ctx, cost_preset("paper"), [psi_c, v_c])[0] == pytest.approx(expect, rel=1e-13)


def test_smooth_switch_replaces_abs_and_hinge():
    cfg = cost_preset("default")
    assert (cfg.effective_phi, cfg.effective_change) == ("hinge", "abs")
    s = cfg.smoothed()
    assert (s.effective_phi, s.effective_change) == ("smooth-hinge", "smooth-abs")
    assert cost_preset("paper").smoothed().effective_phi == "smooth-abs"


def test_presets_and_config_validation():
    assert CostConfig() == cost_preset("default")
    paper = cost_preset("paper")
    assert paper.weights.goal == paper.weights.fov == 0.0
    with pytest.raises(ValueError, match="name"):
        cost_preset("papr")
    with pytest.raises(ValueError, match="clearence"):
        CostConfig(clearence="paper")  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="risk"):
        Weights(risk=-1.0)


def test_zero_weights_give_a_zero_cost_of_the_right_shape():
    zero = CostConfig(weights=Weights(risk=0, heading=0, speed=0, goal=0, fov=0))
    np.testing.assert_array_equal(direct(make_ctx(), zero, [[0.0, 1.0]] * 4), np.zeros(4))


# --- parameterisations ------------------------------------------------------------------------


def test_potential_field_heading_is_the_direction_of_the_net_force():
    ctx = make_ctx()  # F_att = (0, 1), F_rep = (1, 0)
    prob = AvoidanceProblem(ctx, cost_preset("default"), DecisionConfig())
    traj = prob.trajectory(np.array([1.0, 1.3]))
    assert float(traj.psi_c[0][0]) == pytest.approx(math.pi / 4)
    assert prob.command(np.array([math.sqrt(3.0), 0.9])) == pytest.approx((math.pi / 6, 0.9))
    assert prob.command(np.array([0.0, 0.9]))[0] == pytest.approx(math.pi / 2)


def test_sequence_applies_one_command_per_step():
    ctx = make_ctx()
    prob = AvoidanceProblem(ctx, cost_preset("default"), DecisionConfig(kind="sequence"))
    x = np.array([0.2, 1.1, -0.3, 1.4, 0.5, 0.9])
    traj = prob.trajectory(x)
    state = (0.0, 0.0, 0.0, 1.0)
    for j in range(N):
        out = rollout(NUMPY, *state, x[2 * j], x[2 * j + 1], dt=DT, n_steps=1, params=PARAMS)
        state = tuple(float(o[0]) for o in out)
        np.testing.assert_allclose(
            [traj.px[j, 0], traj.py[j, 0], traj.psi[j, 0], traj.v[j, 0]], state, atol=1e-14
        )
    # Heading term of a sequence: total wrapped change from psi_0 through every command.
    got = AvoidanceProblem(ctx, only("heading"), DecisionConfig(kind="sequence")).evaluate(x[None])
    assert got[0] == pytest.approx(0.2 + 0.5 + 0.8)


def test_held_parameterisations_agree_when_they_command_the_same():
    ctx = make_ctx()
    cost = cost_preset("default")
    pf = AvoidanceProblem(ctx, cost, DecisionConfig())
    di = AvoidanceProblem(ctx, cost, DecisionConfig(kind="direct"))
    sq = AvoidanceProblem(ctx, cost, DecisionConfig(kind="sequence"))
    x_pf = np.array([1.0, 1.3])
    j_dir = di.evaluate(np.array([[math.pi / 4, 1.3]]))
    np.testing.assert_allclose(pf.evaluate(x_pf[None]), j_dir, rtol=1e-13)
    j_seq = sq.evaluate(np.tile([math.pi / 4, 1.3], N)[None])
    np.testing.assert_allclose(j_seq, j_dir, rtol=1e-12)


def test_bounds_and_start_points():
    ctx = make_ctx(psi0=1.0, v0=3.0)
    dec = DecisionConfig(k_max=7.0, v_min=0.2, heading_span=1.0)
    lo, hi = AvoidanceProblem(ctx, cost_preset("default"), dec).bounds
    np.testing.assert_array_equal(lo, [0.0, 0.2])
    np.testing.assert_array_equal(hi, [7.0, 2.0])
    d = AvoidanceProblem(ctx, cost_preset("default"), dec.model_copy(update={"kind": "direct"}))
    np.testing.assert_array_equal(d.bounds[0], [0.0, 0.2])
    np.testing.assert_array_equal(d.bounds[1], [2.0, 2.0])
    np.testing.assert_array_equal(d.start(), [1.0, 2.0])  # speed clipped into bounds
    with pytest.raises(ValueError, match="v_min"):
        AvoidanceProblem(ctx, cost_preset("default"), DecisionConfig(v_min=5.0))


def test_evaluate_checks_the_batch_shape():
    prob = AvoidanceProblem(make_ctx(), cost_preset("default"), DecisionConfig())
    with pytest.raises(ValueError, match="X must have shape"):
        prob.evaluate(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="X must have shape"):
        prob.evaluate(np.zeros(2))


def test_terms_breakdown_sums_to_the_objective():
    ctx = make_ctx()
    prob = AvoidanceProblem(ctx, cost_preset("default"), DecisionConfig(kind="direct"))
    X = np.array([[0.1, 1.0], [0.9, 1.8]])
    parts = prob.terms(X)
    w = cost_preset("default").weights
    total = sum(getattr(w, k) * v for k, v in parts.items())
    np.testing.assert_allclose(total, prob.evaluate(X), rtol=1e-14)


def test_attraction_forms():
    np.testing.assert_allclose(
        attraction_vector(np.zeros(2), np.array([3.0, 4.0]), form="unit", k_att=2.0), [1.2, 1.6]
    )
    np.testing.assert_allclose(
        attraction_vector(np.zeros(2), np.array([3.0, 4.0]), form="linear", k_att=2.0), [6, 8]
    )
    np.testing.assert_array_equal(
        attraction_vector(np.ones(2), np.ones(2), form="unit", k_att=1.0), [0.0, 0.0]
    )
    with pytest.raises(ValueError, match="form"):
        attraction_vector(np.zeros(2), np.ones(2), form="capped", k_att=1.0)


# --- build_problem: precomputation from an SCD result ------------------------------------------


def test_build_problem_precomputes_the_context_from_scd():
    auv = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0)
    t = np.arange(6) * 0.5
    pos = np.stack([np.full(6, -0.5), 3.0 - 0.4 * t], axis=-1)[None]
    cov = np.zeros((1, 6, 2, 2))
    scd = detect(auv, PARAMS, 0.5, pos, cov, np.array([1.0]), ScdConfig())
    tp = np.stack([np.zeros(6), 20.0 + 0.5 * t], axis=-1)
    cases = {
        "predicted": (scd.zone_centres, scd.zone_radii),
        "obstacle": (pos[:, 1:], scd.radii[:, 1:]),
    }
    for clearance, (centres, radius) in cases.items():
        cost = CostConfig(clearance=clearance, mask="step")
        prob = build_problem(scd, auv, PARAMS, 0.5, tp[0], tp, cost, DecisionConfig())
        ctx = prob.context
        np.testing.assert_array_equal(ctx.centre_x, centres[..., 0])
        np.testing.assert_array_equal(ctx.radius, radius)
        np.testing.assert_allclose(ctx.d1, np.linalg.norm(centres, axis=-1))
        np.testing.assert_array_equal(ctx.mask, scd.risk.astype(float))
        np.testing.assert_array_equal(ctx.f_rep, scd.repulsion)
        unit = build_problem(
            scd, auv, PARAMS, 0.5, tp[0], tp, cost, DecisionConfig(repulsion="unit")
        ).context.f_rep
        np.testing.assert_allclose(unit, scd.repulsion / np.linalg.norm(scd.repulsion))
        np.testing.assert_allclose(ctx.f_att, [[0.0, 1.0]])
        assert (ctx.target_xn, ctx.target_yn) == (0.0, 21.25)
    with pytest.raises(ValueError, match="target_prediction"):
        build_problem(scd, auv, PARAMS, 0.5, tp[0], tp[:3], CostConfig(), DecisionConfig())


def test_numpy_backend_layout():
    bk = NumpyBatch()
    a = np.arange(6.0).reshape(2, 3)  # (N, B)
    assert bk.per_obstacle_step(a, 4).shape == (1, 2, 3)
    np.testing.assert_array_equal(bk.total(np.ones((4, 2, 3))), [8.0, 8.0, 8.0])
    np.testing.assert_array_equal(bk.last(a), [3.0, 4.0, 5.0])


@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("term", ["heading", "speed"])
def test_vectorised_sequence_changes_equal_the_per_command_loop(smooth, term):
    """The numpy batch takes the N command changes in one pass; the same value as the sum of
    the per-command penalties (the CasADi backend's column of changes)."""
    from types import SimpleNamespace

    from toolkit.cost import TERMS, Settings, penalty, term_value
    from toolkit.cost.backend import NumpyBatch
    from toolkit.ops import wrap_angle

    rng = np.random.default_rng(7)
    cmds = list(rng.uniform(-4.0, 4.0, (12, 9)))  # 12 commands for 9 candidates, wrapping
    traj = SimpleNamespace(psi_c=cmds, v_c=cmds)
    ctx = SimpleNamespace(psi0=0.3, v0=1.1)
    s = Settings.of(CostConfig(smooth=smooth))
    fast = term_value(NumpyBatch(), TERMS[term], traj, ctx, s)
    loop = np.zeros(9)
    prev = ctx.psi0 if term == "heading" else ctx.v0
    for c in cmds:
        d = wrap_angle(NUMPY, c - prev) if term == "heading" else c - prev
        loop = loop + penalty(NUMPY, s.change, d, eps=s.eps, beta=s.beta)
        prev = c
    assert fast.shape == (9,)
    np.testing.assert_allclose(fast, loop, rtol=1e-14, atol=0)
