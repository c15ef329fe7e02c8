"""Best-first search (eq. 3.11), prediction (§3.5) and the tracker config."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.tracking.config import (
    DEFAULT_STAGES,
    SearchConfig,
    SearchStage,
    TrackConfig,
    config_from_dict,
    config_to_dict,
)
from hiatrack.tracking.predict import predict
from hiatrack.tracking.search import best_first


def quadratic(target):
    calls = []

    def evaluate(parent, children):
        calls.append((None if parent is None else parent.copy(), children.copy()))
        return np.sum((children - target) ** 2, axis=1).astype(float)

    return evaluate, calls


def test_best_first_finds_the_minimum_of_a_bowl_and_keeps_the_budget():
    target = np.array([2, -3, 1])
    evaluate, calls = quadratic(target)
    res = best_first(evaluate, 3, [-3] * 3, [3] * 3, budget=200)
    np.testing.assert_array_equal(res.best, target)
    assert res.best_score == 0 and res.evaluations <= 200
    # every evaluated child is one step from its parent, and never evaluated twice
    seen = set()
    for parent, children in calls:
        for c in children:
            assert c.tobytes() not in seen
            seen.add(c.tobytes())
            if parent is not None:
                assert np.abs(c - parent).sum() == 1
    assert res.evaluations == len(seen)


def test_best_first_stays_in_bounds_and_dismisses_invalid_states():
    target = np.array([5, 5])
    evaluate, calls = quadratic(target)
    valid = lambda s: s[:, 0] <= 1  # noqa: E731
    res = best_first(evaluate, 2, [-2, -2], [2, 2], budget=100, valid=valid)
    np.testing.assert_array_equal(res.best, [1, 2])  # the best reachable lattice point
    for _, children in calls:
        assert np.all(np.abs(children) <= 2) and np.all(children[:, 0] <= 1)


def test_budget_is_exact():
    evaluate, _ = quadratic(np.array([9, 9, 9, 9]))
    res = best_first(evaluate, 4, [-9] * 4, [9] * 4, budget=17)
    assert res.evaluations == 17


def test_best_first_equals_exhaustive_search_on_a_unimodal_lattice():
    rng = np.random.default_rng(3)
    for _ in range(5):
        target = rng.integers(-2, 3, 3)
        weights = rng.uniform(0.5, 2, 3)

        def evaluate(parent, children, target=target, weights=weights):
            return np.sum(weights * np.abs(children - target), axis=1)

        res = best_first(evaluate, 3, [-2] * 3, [2] * 3, budget=125)
        grid = np.array(list(itertools.product(range(-2, 3), repeat=3)))
        want = grid[np.argmin(evaluate(None, grid))]
        np.testing.assert_array_equal(res.best, want)


def test_prediction_constant_and_constant_acceleration():
    t = np.arange(6, dtype=float)
    history = np.stack([3 + 2 * t - 0.5 * t ** 2] * 22, axis=1)
    np.testing.assert_array_equal(predict(history), history[-1])
    want = 3 + 2 * 6 - 0.5 * 36
    np.testing.assert_allclose(predict(history, mode="acceleration", window=4), want)
    # two states: constant velocity
    np.testing.assert_allclose(predict(history[:2], mode="acceleration"), 2 * history[1]
                               - history[0])
    with pytest.raises(HiatrackError):
        predict(np.zeros((0, 22)))


def test_config_round_trip_and_errors():
    cfg = TrackConfig()
    assert config_from_dict(config_to_dict(cfg)) == cfg
    assert [s.units for s in DEFAULT_STAGES] == [(0,), (0, 1, 2), (3, 4)]
    assert [len(s.parameters) for s in DEFAULT_STAGES] == [5, 9, 8]
    assert [s.budget for s in DEFAULT_STAGES] == [200, 500, 400]
    s = SearchConfig()
    assert s.step_of("root_x") == 50 and s.bound_of("root_x") == 100
    assert s.step_of("l_elbow_flexion") == 5 and s.bound_of("l_elbow_flexion") == 15
    with pytest.raises(HiatrackError, match="unknown key"):
        config_from_dict({"search": {"angle_stp": 4}})
    with pytest.raises(HiatrackError, match="unknown parameter"):
        config_from_dict({"search": {"stage": [{"name": "x", "parameters": ["elbow"],
                                                "budget": 5}]}})
    with pytest.raises(HiatrackError, match="budget"):
        SearchStage("x", ("root_x",), 0)
    with pytest.raises(HiatrackError, match="prediction"):
        TrackConfig(prediction="kalman")
    custom = config_from_dict({"search": {"stage": [{"name": "all", "parameters": ["root_x",
                                                                                   "root_y"],
                                                     "budget": 7}], "steps": {"root_x": 10.0}},
                               "prediction": "acceleration"})
    assert custom.search.stages[0].budget == 7 and custom.search.step_of("root_x") == 10.0


def test_folding_negative_elevations_keeps_the_pose():
    from hiatrack.body import default_model
    from hiatrack.tracking.evaluate import EULER_TRIPLES, canonical_angles

    model = default_model()
    rng = np.random.default_rng(0)
    poses = np.zeros((40, 22))
    poses[:, 2] = 1100
    poses[:, 3:] = rng.uniform(-60, 60, (40, 19))
    folded = canonical_angles(poses)
    a, b = model.forward_kinematics(poses), model.forward_kinematics(folded)
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-9)
    np.testing.assert_allclose(a.rotations, b.rotations, atol=1e-12)
    for e, ab, tw in EULER_TRIPLES:
        assert np.all(folded[:, e] >= 0)
        for i in (ab, tw):
            assert np.all((folded[:, i] >= -180) & (folded[:, i] <= 180))
    keep = np.all(poses[:, [e for e, _, _ in EULER_TRIPLES]] >= 0, axis=1)
    np.testing.assert_array_equal(folded[keep], poses[keep])
