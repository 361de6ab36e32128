"""Micro-benchmarks of the tracking library against filterpy, scikit-fuzzy and Stone Soup.

Each ``bench_*(quick)`` returns ``{"ours_ms", "peer", "peer_ms", "speedup", "target"}``
(``speedup = peer_ms / ours_ms``) plus extra fields. Ours and the peer are timed in
alternating rounds (median of per-round medians, :func:`studies.bench._timing.median_ms`),
on the same model and data, so that the shared machine's drift hits both alike.

- ``fuzzy``: one lambda evaluation (Table 2 engine) vs ``ControlSystemSimulation.compute()``
  on the same rules and memberships, fresh inputs every call. Primary: centroid vs
  centroid (skfuzzy's method), ours through the compiled centroid when there is a compiler
  (``centroid_path``; the numpy path of the same engine is ``ours_centroid_numpy_ms``, timed
  in the same rounds); the paper's weighted average, which skfuzzy lacks, and the per-input
  cost of a batched call are extra fields.
- ``kalman``: one 2D Singer filter step (``predict()`` then Joseph ``update()``) for one
  object vs filterpy's ``KalmanFilter`` on the same 6-state model; extra: the fused
  ``predict_update()`` cycle and the whole ``TrackerBank.step`` of a one-object Singer bank
  (what the episode runner calls per sample), and 100 objects in one batched call vs 100
  filterpy filters.
- ``imm``: one 2D IMM step over three models vs filterpy's ``IMMEstimator``.
- ``singer``: the same 2D Singer step vs Stone Soup's ``Singer`` model with
  ``KalmanPredictor``/``KalmanUpdater``.
- ``predict_n``: Eq. (16), N = 5 steps for 100 obstacles in one call (requirement < 0.5 ms);
  no peer.
- ``imm-kernel``: the "imm-igauss" bank's IMM work of one planner step (the Eq. 16 horizon,
  N = 5, with its covariances, and the measurement update) for M = 6 objects (a target and
  five obstacles), compiled (:mod:`toolkit.tracking._imm_kernel`) vs the numpy path
  (:func:`~toolkit.tracking.imm.imm_horizon`, :func:`~toolkit.tracking.imm.imm_update`) on the
  same fresh states (no target; the effect on an episode is ``episode-kernels`` of
  :mod:`studies.bench.throughput`). Without a C compiler it reports why and no figures.
"""

from __future__ import annotations

import datetime
import statistics
from collections.abc import Callable
from typing import Any

import numpy as np

from ._timing import median_ms

DT = 0.5
ALPHA, SIGMA2 = 0.3, 0.2
NOISE_VAR = 0.04


def _alternate(
    ours: Callable[[], Any], peer: Callable[[], Any], *, quick: bool, number: int = 1
) -> tuple[float, float]:
    rounds = 2 if quick else 5
    repeats = 30 if quick else 200
    o, p = [], []
    for _ in range(rounds):
        o.append(median_ms(ours, repeats=repeats, warmup=repeats // 5, number=number))
        p.append(median_ms(peer, repeats=repeats, warmup=repeats // 5, number=number))
    return statistics.median(o), statistics.median(p)


def _result(
    ours_ms: float, peer: str | None, peer_ms: float | None, target: float | None, **extra: Any
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "ours_ms": ours_ms,
        "peer": peer,
        "peer_ms": peer_ms,
        "speedup": (peer_ms / ours_ms) if peer_ms else None,
        "target": target,
    }
    out.update(extra)
    return out


def bench_fuzzy(quick: bool) -> dict[str, Any]:
    """Fuzzy lambda: one call of ours vs skfuzzy ``compute()`` (target 500x)."""
    import warnings

    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    from toolkit.tracking.fuzzy import TERMS, FuzzyConfig, FuzzyLambda

    cfg = FuzzyConfig()
    ui = np.linspace(0.0, 1.0, 101)
    lv = np.asarray(cfg.output_levels)
    w = np.asarray(cfg.output_half_widths)
    uo = np.linspace(float(np.min(lv - w)), float(np.max(lv + w)), 101)
    acc, inn = ctrl.Antecedent(ui, "a"), ctrl.Antecedent(ui, "r")
    lam = ctrl.Consequent(uo, "lam", defuzzify_method="centroid")
    for name, ta, tr, lev, hw in zip(
        TERMS, cfg.acceleration_terms, cfg.innovation_terms, lv, w, strict=True
    ):
        acc[name] = fuzz.trapmf(ui, list(ta))
        inn[name] = fuzz.trapmf(ui, list(tr))
        lam[name] = fuzz.trimf(uo, [lev - hw, lev, lev + hw])
    rules = [
        ctrl.Rule(acc[TERMS[i]] & inn[TERMS[j]], lam[cfg.rules[i][j]])
        for i in range(5)
        for j in range(5)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)
    inputs = np.random.default_rng(0).uniform(0.0, 1.0, size=(4096, 2))
    counter = [0]

    def peer() -> None:
        a, r = inputs[counter[0] % 4096]
        counter[0] += 1
        sim.input["a"], sim.input["r"] = a, r
        sim.compute()

    centroid = FuzzyLambda(cfg.model_copy(update={"defuzzification": "centroid"}))
    centroid_numpy = FuzzyLambda(centroid.config, compiled=False)
    weighted = FuzzyLambda(cfg)
    k = [0]

    def ours_centroid() -> None:
        a, r = inputs[k[0] % 4096]
        k[0] += 1
        centroid(a, r)

    def ours_centroid_numpy() -> None:
        a, r = inputs[k[0] % 4096]
        k[0] += 1
        centroid_numpy(a, r)

    def ours_weighted() -> None:
        a, r = inputs[k[0] % 4096]
        k[0] += 1
        weighted(a, r)

    batch = inputs[:1000]
    rounds = 2 if quick else 5
    peer_r, cen_r, cnp_r, wav_r = [], [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # skfuzzy 0.5 on numpy 2
        for _ in range(rounds):  # interleaved, so that load drift hits both alike
            peer_r.append(median_ms(peer, repeats=10 if quick else 30, warmup=3))
            cen_r.append(median_ms(ours_centroid, repeats=100 if quick else 600, warmup=50))
            cnp_r.append(median_ms(ours_centroid_numpy, repeats=100 if quick else 600, warmup=50))
            wav_r.append(median_ms(ours_weighted, repeats=100 if quick else 600, warmup=50))
    peer_ms = statistics.median(peer_r)
    ours_c, ours_w = statistics.median(cen_r), statistics.median(wav_r)
    ours_np = statistics.median(cnp_r)
    batch_w = median_ms(
        lambda: weighted(batch[:, 0], batch[:, 1]), repeats=20 if quick else 100, warmup=5
    )
    batch_c = median_ms(
        lambda: centroid(batch[:, 0], batch[:, 1]), repeats=20 if quick else 100, warmup=5
    )
    return _result(
        ours_c,
        "skfuzzy ControlSystemSimulation.compute() (centroid, 101-point universes)",
        peer_ms,
        500.0,
        defuzzification="centroid (like for like)",
        centroid_path="compiled" if centroid._centroid_kernel is not None else "numpy",
        ours_centroid_numpy_ms=ours_np,
        speedup_centroid_numpy=peer_ms / ours_np,
        ours_weighted_average_ms=ours_w,
        speedup_weighted_average=peer_ms / ours_w,
        ours_batch1000_per_input_us_weighted=1e3 * batch_w / 1000,
        ours_batch1000_per_input_us_centroid=1e3 * batch_c / 1000,
    )


def _singer_2d() -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from toolkit.tracking import models as M

    m = M.singer(DT, ALPHA, SIGMA2)
    h = np.zeros((2, 6))
    h[0, 0] = h[1, 3] = 1.0
    return m, M.block_diag_2d(m.phi), M.block_diag_2d(m.q), h, NOISE_VAR * np.eye(2)


def _filterpy_kf(f: np.ndarray, q: np.ndarray, h: np.ndarray, r: np.ndarray) -> Any:
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.F, kf.Q, kf.H, kf.R = f.copy(), q.copy(), h.copy(), r.copy()
    return kf


def bench_kalman(quick: bool) -> dict[str, Any]:
    """2D Kalman step, one object: ours (per-axis batched) vs filterpy (target 1x)."""
    from toolkit.tracking import kalman as K
    from toolkit.tracking import models as M

    model, f, q, h, r = _singer_2d()
    z = np.array([1.0, 2.0])
    kf = _filterpy_kf(f, q, h, r)
    z_col = z.reshape(2, 1)
    h1 = M.position_measurement(3)
    r1 = np.full((1, 1), NOISE_VAR)
    state = [K.GaussianState(np.zeros((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)).copy())]
    z_axes = z[:, None]

    def ours() -> None:
        s = K.predict(state[0], model)
        state[0] = K.update(s, z_axes, h1, r1, validate=False).state

    def peer() -> None:
        kf.predict()
        kf.update(z_col)

    ours_ms, peer_ms = _alternate(ours, peer, quick=quick)

    # What the tracker bank runs per sample: the fused cycle, and the whole bank step (z check,
    # fused cycle, innovation and history bookkeeping) of a one-object Singer bank.
    fused = [state[0]]

    def ours_fused() -> None:
        fused[0] = K.predict_update(fused[0], model, z_axes, h1, r1)[1].state

    from toolkit.tracking.bank import TrackerConfig, make_tracker

    cfg = TrackerConfig(model="singer", singer_alpha=ALPHA, singer_sigma2=SIGMA2)
    bank = make_tracker(cfg, n_objects=1, dt=DT, noise_std=NOISE_VAR**0.5)
    z_bank = z[None, :]
    bank.step(z_bank)

    def ours_bank() -> None:
        bank.step(z_bank)

    fused_ms, peer_f_ms = _alternate(ours_fused, peer, quick=quick)
    bank_ms, peer_b_ms = _alternate(ours_bank, peer, quick=quick)
    extra: dict[str, float] = {
        "ours_predict_update_ms": fused_ms,
        "speedup_predict_update": peer_f_ms / fused_ms,
        "ours_bank_step_ms": bank_ms,
        "speedup_bank_step": peer_b_ms / bank_ms,
    }
    for n_obj in (2, 100):
        kfs = [_filterpy_kf(f, q, h, r) for _ in range(n_obj)]
        zs = np.random.default_rng(0).normal(size=(n_obj, 2))
        zs_col = [zz.reshape(2, 1) for zz in zs]
        batch = [
            K.GaussianState(
                np.zeros((n_obj, 2, 3)), np.broadcast_to(np.eye(3), (n_obj, 2, 3, 3)).copy()
            )
        ]
        zb = zs[..., None]

        def ours_batch(batch: list[K.GaussianState] = batch, zb: np.ndarray = zb) -> None:
            s = K.predict(batch[0], model)
            batch[0] = K.update(s, zb, h1, r1, validate=False).state

        def peer_batch(kfs: list[Any] = kfs, zs_col: list[np.ndarray] = zs_col) -> None:
            for kfi, zz in zip(kfs, zs_col, strict=True):
                kfi.predict()
                kfi.update(zz)

        ob, pb = _alternate(ours_batch, peer_batch, quick=True)
        extra[f"ours_{n_obj}_objects_ms"] = ob
        extra[f"peer_{n_obj}_filters_ms"] = pb
        extra[f"speedup_{n_obj}_objects"] = pb / ob
    return _result(
        ours_ms,
        "filterpy KalmanFilter.predict()+update() (6-state 2D Singer)",
        peer_ms,
        1.0,
        **extra,
    )


def bench_imm(quick: bool) -> dict[str, Any]:
    """One 2D IMM step over three models: ours vs filterpy IMMEstimator (target 5x)."""
    from filterpy.kalman import IMMEstimator

    from toolkit.tracking import kalman as K
    from toolkit.tracking import models as M
    from toolkit.tracking.imm import IMMState, imm_predict, imm_update

    ms = [M.singer(DT, a, s) for a, s in [(0.05, 0.05), (0.5, 0.2), (2.0, 1.0)]]
    f = np.stack([M.block_diag_2d(m.phi) for m in ms])
    q = np.stack([M.block_diag_2d(m.q) for m in ms])
    _, _, _, h, r = _singer_2d()
    trans = np.array([[0.9, 0.05, 0.05], [0.05, 0.9, 0.05], [0.05, 0.05, 0.9]])
    mu0 = np.full(3, 1 / 3)
    peer_imm = IMMEstimator([_filterpy_kf(f[i], q[i], h, r) for i in range(3)], mu0.copy(), trans)
    state = [IMMState(K.GaussianState(np.zeros((3, 6)), np.tile(np.eye(6), (3, 1, 1))), mu0)]
    zs = np.random.default_rng(0).normal(size=(512, 2)) * 0.2 + np.linspace(0, 50, 512)[:, None]
    i = [0, 0]

    def ours() -> None:
        z = zs[i[0] % 512]
        i[0] += 1
        state[0] = imm_update(imm_predict(state[0], trans, f, q), z, h, r, validate=False).state

    def peer() -> None:
        z = zs[i[1] % 512]
        i[1] += 1
        peer_imm.predict()
        peer_imm.update(z.reshape(2, 1))

    ours_ms, peer_ms = _alternate(ours, peer, quick=quick)
    return _result(
        ours_ms, "filterpy IMMEstimator.predict()+update() (3 x 6-state KF)", peer_ms, 5.0
    )


def bench_singer(quick: bool) -> dict[str, Any]:
    """2D Singer step: ours vs Stone Soup Singer + KalmanPredictor/KalmanUpdater."""
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, Singer
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import GaussianState as SSGaussianState
    from stonesoup.updater.kalman import KalmanUpdater

    from toolkit.tracking import kalman as K
    from toolkit.tracking import models as M

    model = M.singer(DT, ALPHA, SIGMA2)
    q_diff = 2 * ALPHA * SIGMA2  # Stone Soup's noise_diff_coeff is the white-noise density
    transition = CombinedLinearGaussianTransitionModel(
        [Singer(noise_diff_coeff=q_diff, damping_coeff=ALPHA) for _ in range(2)]
    )
    meas = LinearGaussian(ndim_state=6, mapping=(0, 3), noise_covar=NOISE_VAR * np.eye(2))
    predictor, updater = KalmanPredictor(transition), KalmanUpdater(meas)
    t0 = datetime.datetime(2024, 1, 1)
    step = datetime.timedelta(seconds=DT)
    ss = [SSGaussianState(np.zeros((6, 1)), np.eye(6), timestamp=t0)]
    z = np.array([[1.0], [2.0]])

    def peer() -> None:
        prior = predictor.predict(ss[0], timestamp=ss[0].timestamp + step)
        det = Detection(z, timestamp=prior.timestamp, measurement_model=meas)
        ss[0] = updater.update(SingleHypothesis(prior, det))

    h1 = M.position_measurement(3)
    r1 = np.full((1, 1), NOISE_VAR)
    state = [K.GaussianState(np.zeros((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)).copy())]

    def ours() -> None:
        state[0] = K.update(K.predict(state[0], model), z, h1, r1, validate=False).state

    peer()
    ours()
    # Same model: the two filters agree after one step from the same prior.
    agree = bool(
        np.allclose(
            K.to_joint(state[0]).mean, np.asarray(ss[0].state_vector, dtype=float)[:, 0], atol=1e-6
        )
    )
    ours_ms, peer_ms = _alternate(ours, peer, quick=quick)
    return _result(
        ours_ms,
        "stonesoup Singer x2 + KalmanPredictor.predict + KalmanUpdater.update",
        peer_ms,
        1.0,
        first_step_agrees=agree,
    )


def bench_predict_n(quick: bool) -> dict[str, Any]:
    """Eq. (16): N = 5 for 100 obstacles in one call (requirement < 0.5 ms; no peer)."""
    from toolkit.tracking import kalman as K
    from toolkit.tracking import models as M
    from toolkit.tracking.bank import TrackerConfig, make_tracker

    rng = np.random.default_rng(0)
    model = M.current_statistical(DT, ALPHA)
    n_obj = 100
    mean = rng.normal(size=(n_obj, 2, 3))
    a = rng.normal(size=(n_obj, 2, 3, 3))
    state = K.GaussianState(mean, a @ a.swapaxes(-1, -2) + np.eye(3))
    q = model.noise(rng.uniform(0.01, 0.1, size=(n_obj, 2)))
    assert model.u is not None
    drift = model.u * mean[..., 2:3]
    repeats = 50 if quick else 500
    core = median_ms(lambda: K.predict_n(state, model.phi, q, 5, drift), repeats=repeats, warmup=20)
    bank = make_tracker(TrackerConfig(model="igauss"), n_objects=n_obj, dt=DT, noise_std=0.1)
    for k in range(5):
        bank.step(rng.normal(size=(n_obj, 2)) + k)
    full = median_ms(lambda: bank.predict(5), repeats=repeats, warmup=20)
    return _result(
        core,
        None,
        None,
        None,
        requirement_ms=0.5,
        meets_requirement=core < 0.5,
        bank_predict_ms=full,
        bank_meets_requirement=full < 0.5,
    )


def bench_imm_kernel(quick: bool) -> dict[str, Any]:
    """The bank's IMM per planner step, compiled vs numpy (no target: a measured choice; the
    episode-level effect is ``episode-kernels``)."""
    from toolkit.tracking import _imm_kernel
    from toolkit.tracking import kalman as K
    from toolkit.tracking import models as M
    from toolkit.tracking.imm import IMMState, imm_horizon, imm_update

    why = _imm_kernel.unavailable()
    if why:
        return _result(float("nan"), None, None, None, unavailable=why)
    cs = M.current_statistical(DT, np.array([0.05, 0.5, 2.0]))
    assert cs.u is not None
    phi, qu = M.block_diag_2d(cs.phi), M.block_diag_2d(cs.q_unit)
    u = np.concatenate([cs.u, cs.u], axis=-1)
    acc_of = np.array([2, 2, 2, 5, 5, 5])
    h = np.zeros((2, 6))
    h[0, 0] = h[1, 3] = 1.0
    trans = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]])
    kern = _imm_kernel.imm_kernel(trans, phi, u, acc_of, h)
    assert kern is not None
    rng = np.random.default_rng(0)
    m, pool = 6, 256
    states, qs, zs = [], [], []
    for _ in range(pool):  # fresh inputs every call
        a = rng.normal(size=(m, 3, 6, 6))
        cov = a @ a.swapaxes(-1, -2) + 0.1 * np.eye(6)
        mu = rng.dirichlet(np.ones(3), size=m)
        states.append(IMMState(K.GaussianState(rng.normal(size=(m, 3, 6)) * 20.0, cov), mu))
        qs.append(rng.uniform(0.001, 0.5, size=(m, 3, 1, 1)) * qu)
        zs.append(rng.normal(size=(m, 2)) * 20.0)
    r = 0.3**2 * np.eye(2)
    i = [0, 0]

    def drift(x0: np.ndarray) -> np.ndarray:
        return u * x0[..., acc_of]

    def ours() -> None:
        k = i[0] % pool
        i[0] += 1
        hz = kern.horizon(states[k], qs[k], 5)
        prior = IMMState.trusted(
            K.GaussianState.trusted(hz.mode_means[:, 1], hz.mode_covs()[:, 1]),
            hz.probabilities[:, 1],
        )
        kern.update(prior, zs[k], r)

    def peer() -> None:
        k = i[1] % pool
        i[1] += 1
        hz = imm_horizon(states[k], trans, phi, qs[k], 5, drift)
        hz.cov()
        prior = IMMState.trusted(
            K.GaussianState.trusted(hz.mode_means[:, 1], hz.mode_covs()[:, 1]),
            hz.probabilities[:, 1],
        )
        imm_update(prior, zs[k], h, r, validate=False)

    ours_ms, peer_ms = _alternate(ours, peer, quick=quick)
    return _result(
        ours_ms, "numpy imm_horizon(N=5, covariances) + imm_update, M = 6", peer_ms, None
    )


BENCHMARKS: dict[str, Callable[[bool], dict[str, Any]]] = {
    "imm-kernel": bench_imm_kernel,
    "fuzzy": bench_fuzzy,
    "kalman": bench_kalman,
    "imm": bench_imm,
    "singer": bench_singer,
    "predict_n": bench_predict_n,
}
