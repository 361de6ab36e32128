"""Fuzzy lambda (Table 2): against scikit-fuzzy's ControlSystem and a literal reference."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from toolkit.tracking.fuzzy import TABLE_2, TERMS, FuzzyConfig, FuzzyLambda, normalise_inputs

# skfuzzy 0.5 calls np.maximum with a positional out argument.
pytestmark = pytest.mark.filterwarnings(
    "ignore:Passing more than 2 positional arguments:DeprecationWarning"
)

# A non-uniform configuration (plateaus, shoulders, unequal output widths), vertices on the
# 0.01 input grid so that scikit-fuzzy's sampled memberships are exact there.
SKEWED = FuzzyConfig(
    acceleration_terms=(
        (0.0, 0.0, 0.1, 0.3),
        (0.05, 0.2, 0.3, 0.45),
        (0.3, 0.45, 0.55, 0.7),
        (0.5, 0.7, 0.8, 0.95),
        (0.8, 0.95, 1.0, 1.0),
    ),
    innovation_terms=(
        (0.0, 0.0, 0.0, 0.2),
        (0.0, 0.2, 0.2, 0.4),
        (0.2, 0.4, 0.5, 0.7),
        (0.5, 0.7, 0.7, 0.9),
        (0.7, 0.9, 1.0, 1.0),
    ),
    output_levels=(0.1, 0.5, 1.0, 1.6, 2.5),
    output_half_widths=(0.3, 0.45, 0.5, 0.6, 0.9),
)


def _skfuzzy_sim(cfg: FuzzyConfig, n_out: int = 10001, cache: bool = False) -> tuple[Any, Any]:
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    ui = np.linspace(0.0, 1.0, 101)
    lv = np.asarray(cfg.output_levels)
    w = np.asarray(cfg.output_half_widths)
    uo = np.linspace(float(np.min(lv - w)), float(np.max(lv + w)), n_out)
    acc = ctrl.Antecedent(ui, "a")
    inn = ctrl.Antecedent(ui, "r")
    lam = ctrl.Consequent(uo, "lam", defuzzify_method="centroid")
    for name, t in zip(TERMS, cfg.acceleration_terms, strict=True):
        acc[name] = fuzz.trapmf(ui, list(t))
    for name, t in zip(TERMS, cfg.innovation_terms, strict=True):
        inn[name] = fuzz.trapmf(ui, list(t))
    for name, lev, hw in zip(TERMS, lv, w, strict=True):
        lam[name] = fuzz.trimf(uo, [lev - hw, lev, lev + hw])
    rules = [
        ctrl.Rule(acc[TERMS[i]] & inn[TERMS[j]], lam[cfg.rules[i][j]])
        for i in range(5)
        for j in range(5)
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=cache), lam


def _inputs(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    # Random points plus grid corners and term vertices, where kinks and shoulders sit.
    special = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.25, 0.5], [0.7, 0.2]])
    return np.concatenate([special, rng.uniform(0.0, 1.0, size=(n, 2))])


@pytest.mark.parametrize("cfg", [FuzzyConfig(), SKEWED], ids=["uniform", "skewed"])
def test_centroid_matches_skfuzzy(cfg: FuzzyConfig) -> None:
    # skfuzzy integrates the aggregate exactly on its sampled universe (plus the cut points);
    # with 10001 output samples its remaining discretisation error is ~3e-8.
    sim, _ = _skfuzzy_sim(cfg)
    engine = FuzzyLambda(cfg.model_copy(update={"defuzzification": "centroid"}))
    x = _inputs(1, 10)
    ours = engine(x[:, 0], x[:, 1])
    for (a, r), mine in zip(x, ours, strict=True):
        sim.input["a"], sim.input["r"] = a, r
        sim.compute()
        assert abs(sim.output["lam"] - mine) < 1e-6


@pytest.mark.parametrize("cfg", [FuzzyConfig(), SKEWED], ids=["uniform", "skewed"])
def test_weighted_average_equals_direct_computation_from_skfuzzy_activations(
    cfg: FuzzyConfig,
) -> None:
    # skfuzzy has no weighted-average defuzzifier for Mamdani systems: compare the output-term
    # activations (its accumulated cuts) and compute sum(W l) / sum(W) from skfuzzy's own.
    sim, lam = _skfuzzy_sim(cfg, n_out=101, cache=True)  # without its cache skfuzzy clears the cuts
    engine = FuzzyLambda(cfg)
    x = _inputs(2, 10)
    ours = engine(x[:, 0], x[:, 1])
    act = engine.activations(x[:, 0], x[:, 1])
    levels = np.asarray(cfg.output_levels)
    for k, (a, r) in enumerate(x):
        sim.input["a"], sim.input["r"] = a, r
        sim.compute()
        w_sk = np.array([lam[name].membership_value[sim] or 0.0 for name in TERMS], dtype=float)
        np.testing.assert_allclose(act[k], w_sk, atol=1e-12)
        assert ours[k] == pytest.approx(w_sk @ levels / w_sk.sum(), abs=1e-12)


def _literal_reference(cfg: FuzzyConfig, a: float, r: float) -> float:
    def trap(x: float, t: tuple[float, float, float, float]) -> float:
        lo, b, c, hi = t
        up = 1.0 if b == lo and x >= lo else (x - lo) / (b - lo) if b > lo else 0.0
        down = 1.0 if c == hi and x <= hi else (hi - x) / (hi - c) if hi > c else 0.0
        return max(0.0, min(1.0, up, down))

    activation = dict.fromkeys(TERMS, 0.0)
    for i, ta in enumerate(cfg.acceleration_terms):
        for j, tr in enumerate(cfg.innovation_terms):
            c = cfg.rules[i][j]
            activation[c] = max(activation[c], min(trap(a, ta), trap(r, tr)))
    num = sum(activation[n] * lev for n, lev in zip(TERMS, cfg.output_levels, strict=True))
    return num / sum(activation.values())


def test_weighted_average_equals_literal_loop_and_batches() -> None:
    engine = FuzzyLambda(SKEWED)
    x = _inputs(3, 200)
    ours = engine(x[:, 0], x[:, 1])
    ref = np.array([_literal_reference(SKEWED, a, r) for a, r in x])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
    grid = engine(x[:12, 0].reshape(3, 4), x[:12, 1].reshape(3, 4))
    assert grid.shape == (3, 4)
    np.testing.assert_array_equal(grid.reshape(-1), ours[:12])
    assert np.shape(engine(0.2, x[:5, 1])) == (5,)


def test_table_2_corners() -> None:
    engine = FuzzyLambda(FuzzyConfig())
    lv = dict(zip(TERMS, FuzzyConfig().output_levels, strict=True))
    # Pure corners fire a single rule: (VS, VS) -> S, (VS, VB) -> VB, (VB, VB) -> S, (M, M) -> M.
    for (a, r), (i, j) in {(0.0, 0.0): (0, 0), (0.0, 1.0): (0, 4), (1.0, 1.0): (4, 4)}.items():
        assert float(engine(a, r)) == pytest.approx(lv[TABLE_2[i][j]])
    assert float(engine(0.5, 0.5)) == pytest.approx(lv["M"])
    centroid = FuzzyLambda(FuzzyConfig(defuzzification="centroid"))
    assert float(centroid(0.0, 1.0)) == pytest.approx(lv["VB"])  # symmetric triangle


def test_no_rule_fires_gives_fallback() -> None:
    gap = ((0.0, 0.0, 0.0, 0.1),) + ((0.9, 0.95, 0.95, 1.0),) * 4
    cfg = FuzzyConfig(acceleration_terms=gap, fallback=0.77)  # type: ignore[arg-type]
    assert float(FuzzyLambda(cfg)(0.5, 0.5)) == pytest.approx(0.77)
    cen = cfg.model_copy(update={"defuzzification": "centroid"})
    assert float(FuzzyLambda(cen)(0.5, 0.5)) == pytest.approx(0.77)


def test_normalise_inputs() -> None:
    cfg = FuzzyConfig(acceleration_scale=2.0, innovation_scale=3.0)
    a, r = normalise_inputs([-1.0, 5.0], [0.6, -30.0], [0.04, 0.04], cfg)
    np.testing.assert_allclose(a, [0.5, 1.0])
    np.testing.assert_allclose(r, [1.0, 1.0])
    a, r = normalise_inputs(0.0, 0.3, 0.04, cfg)
    assert float(a) == 0.0 and float(r) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("update", "match"),
    [
        ({"acceleration_terms": ((0.2, 0.1, 0.3, 0.4),) * 5}, "a <= b <= c <= d"),
        ({"output_levels": (1.0, 0.5, 1.0, 1.5, 2.0)}, "non-decreasing"),
        ({"output_half_widths": (0.4, 0.0, 0.4, 0.4, 0.4)}, "> 0"),
        ({"rules": TABLE_2[:4]}, "5 x 5"),
        ({"rules": (("S", "M", "B", "VB", "XL"), *TABLE_2[1:])}, "may only use"),
        ({"acceleration_scale": 0.0}, "greater than 0"),
        ({"unknown": 1}, "Extra inputs"),
    ],
)
def test_bad_config_raises(update: dict[str, Any], match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        FuzzyConfig(**update)


@pytest.mark.parametrize("cfg", [FuzzyConfig(), SKEWED], ids=["uniform", "skewed"])
def test_one_input_paths_agree_with_the_batched_engine(cfg: FuzzyConfig) -> None:
    # One (a, r) pair takes the scalar paths (activations, centroid); a batch the vectorised
    # ones. Activations are bit for bit the same; the centroid sums in another order.
    x = _inputs(7, 200)
    for defuzz in ("weighted-average", "centroid"):
        engine = FuzzyLambda(cfg.model_copy(update={"defuzzification": defuzz}))
        batch_act = engine.activations(x[:, 0], x[:, 1])
        batch = engine(x[:, 0], x[:, 1])
        for i, (a, r) in enumerate(x):
            assert engine.activations(a, r).tobytes() == batch_act[i].tobytes()
            assert engine.activations(float(a), np.float64(r)).tobytes() == batch_act[i].tobytes()
            assert float(engine(a, r)) == pytest.approx(float(batch[i]), rel=1e-12, abs=1e-15)
