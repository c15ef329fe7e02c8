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
    from hiatrack.tracking.evaluate import EULER_TRIPLES

    euler = [i for triple in EULER_TRIPLES for i in triple]
    plain = [i for i in range(22) if i not in euler]
    t = np.arange(6, dtype=float)
    history = np.zeros((6, 22))
    history[:, plain] = (3 + 2 * t - 0.5 * t ** 2)[:, None]
    np.testing.assert_array_equal(predict(history), history[-1])
    want = 3 + 2 * 6 - 0.5 * 36
    np.testing.assert_allclose(predict(history, mode="acceleration", window=4)[plain], want)
    np.testing.assert_allclose(predict(history, mode="velocity", window=2)[plain],
                               2 * history[-1, plain] - history[-2, plain])
    # two states: constant velocity
    np.testing.assert_allclose(predict(history[:2], mode="acceleration")[plain],
                               2 * history[1, plain] - history[0, plain])
    with pytest.raises(HiatrackError):
        predict(np.zeros((0, 22)))


@pytest.mark.parametrize("mode", ["velocity", "acceleration"])
def test_prediction_extrapolates_joint_rotations_as_rotations(mode):
    """A limb turning at a constant rate about a fixed axis of its own frame
    is predicted exactly, also when it swings past the vertical, where its
    Euler abduction jumps by over 60 degrees in a frame."""
    from hiatrack.body.euler import euler_zyz_to_matrix, matrix_to_euler_zyz
    from hiatrack.geometry import rodrigues_to_matrix, rotation_angle_deg
    from hiatrack.tracking.evaluate import EULER_TRIPLES

    R0 = euler_zyz_to_matrix(*np.radians([70.0, 12.0, 0.0]))
    omega = np.radians([0.8, -4.0, 0.0])  # per frame, local axes
    frames = np.arange(7)
    R = R0 @ rodrigues_to_matrix(frames[:, None] * omega)
    phi, theta, psi = (np.degrees(a) for a in matrix_to_euler_zyz(R))
    history = np.zeros((7, 22))
    e, a, tw = EULER_TRIPLES[3]  # left hip
    history[:, a], history[:, e], history[:, tw] = phi, theta, psi
    assert np.max(np.abs(np.diff(phi))) > 60  # the jump the polynomial cannot follow
    got = predict(history[:-1], mode=mode, window=4)
    R_got = euler_zyz_to_matrix(*np.radians([got[a], got[e], got[tw]]))
    assert rotation_angle_deg(R_got, R[-1]) < 1e-6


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
    for key, bad in (("facing_frames", -1), ("facing_frames", 2.5), ("facing_margin", 0.9)):
        with pytest.raises(HiatrackError, match=key):
            config_from_dict({key: bad})
    assert config_from_dict({"facing_frames": 0}).facing_frames == 0
    for key, bad in (("passes", 0), ("refine", 1.5), ("refine", 0), ("rotations", "quat"),
                     ("reassign", "yes")):
        with pytest.raises(HiatrackError, match=key):
            config_from_dict({"search": {key: bad}})
    assert config_from_dict({"search": {"passes": 1, "rotations": "euler"}}).search.passes == 1
    custom = config_from_dict({"search": {"stage": [{"name": "all", "parameters": ["root_x",
                                                                                   "root_y"],
                                                     "budget": 7}], "steps": {"root_x": 10.0}},
                               "prediction": "acceleration"})
    assert custom.search.stages[0].budget == 7 and custom.search.step_of("root_x") == 10.0


def test_local_chart_steps_turn_the_joint_about_its_own_axes():
    from hiatrack.body.euler import euler_zyz_to_matrix
    from hiatrack.geometry import rodrigues_to_matrix, rotation_angle_deg
    from hiatrack.tracking.evaluate import EULER_TRIPLES, local_chart_joints, step_locally

    stage = DEFAULT_STAGES[1]  # torso twist + both arms
    joints = local_chart_joints(stage.parameters)
    # the shoulders are stepped locally; the torso (twist alone here) is not
    assert [tuple(p) for _, p in joints] == [EULER_TRIPLES[1], EULER_TRIPLES[2]]
    assert [len(j[0]) for j in joints] == [3, 3]
    origin = np.zeros(22)
    origin[6:14] = [12.0, 60.0, -55.0, 20.0, 3.0, -140.0, 30.0, 10.0]
    rng = np.random.default_rng(1)
    offsets = rng.integers(-3, 4, (50, len(stage.parameters))) * 5.0
    poses = step_locally(origin, offsets, joints)
    from hiatrack.tracking.evaluate import joint_frames

    np.testing.assert_array_equal(
        step_locally(origin, offsets, joints, frames=joint_frames(origin, joints)), poses)
    untouched = [i for i in range(22) if i not in (6, 7, 8, 10, 11, 12)]
    np.testing.assert_array_equal(poses[:, untouched], np.repeat(origin[None], 50, 0)[:, untouched])
    names = list(stage.parameters)
    for cols, (e, a, t) in joints:
        R0 = euler_zyz_to_matrix(*np.radians([origin[a], origin[e], origin[t]]))
        R = euler_zyz_to_matrix(*np.radians([poses[:, a], poses[:, e], poses[:, t]]))
        delta = np.radians(np.stack([offsets[:, cols[1]], offsets[:, cols[0]],
                                     offsets[:, cols[2]]], axis=1))
        np.testing.assert_allclose(R, R0 @ rodrigues_to_matrix(delta), atol=1e-12)
        np.testing.assert_allclose(rotation_angle_deg(R0, R),
                                   np.degrees(np.linalg.norm(delta, axis=1)), atol=1e-6)
        assert np.all((poses[:, e] >= 0) & (poses[:, e] <= 180))
        # a step of the twist slot alone is the Euler twist
        twist_only = np.zeros((1, len(names)))
        twist_only[0, cols[2]] = 5.0
        p = step_locally(origin, twist_only, joints)[0]
        np.testing.assert_allclose(euler_zyz_to_matrix(*np.radians([p[a], p[e], p[t]])),
                                   euler_zyz_to_matrix(*np.radians([origin[a], origin[e],
                                                                    origin[t] + 5.0])),
                                   atol=1e-12)


def test_walking_legs_move_one_local_step_per_frame():
    """In turn-walk the hip abduction jumps by ~70 degrees between frames
    while the leg turns by about 5: the local chart keeps the true next pose
    within the one-step neighbourhood."""
    from pathlib import Path

    from hiatrack.body.euler import euler_zyz_to_matrix
    from hiatrack.geometry import matrix_to_rodrigues
    from hiatrack.io.track_h5 import read_track

    truth = read_track(Path(__file__).parents[2] / "fixtures/turn-walk/ground_truth/track.h5")
    p = truth.poses[0]
    e, a, t = 14, 15, 16  # left hip
    assert np.max(np.abs(np.diff(p[:, a]))) > 60
    R = euler_zyz_to_matrix(*np.radians(p[:, [a, e, t]].T))
    local = np.degrees(matrix_to_rodrigues(np.swapaxes(R[:-1], 1, 2) @ R[1:]))
    assert np.max(np.abs(local)) < 6.0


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
