"""Templates (hiatrack.recognition.templates): cutting, the DTW distance of
segmented patterns, k-medoids against brute force, warping to the reference
and the variance weights of §3.6."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.recognition.features import make_feature_spec
from hiatrack.recognition.synthetic import replay, smooth_random
from hiatrack.recognition.templates import (
    Template,
    cut,
    k_medoids,
    pattern_distances,
    spread,
    suggested_threshold,
    train_templates,
    variance_weights,
    warp_to_reference,
)

SPEC4 = make_feature_spec(("l_shoulder_elevation", "l_shoulder_abduction", "l_shoulder_twist",
                           "l_elbow_flexion"))


def test_cut_by_frame_numbers():
    frames = np.arange(10, 30)
    x = np.arange(40, dtype=float).reshape(20, 2)
    lost = np.zeros(20, bool)
    assert np.array_equal(cut(x, frames, lost, 12, 15), x[2:5])
    with pytest.raises(HiatrackError, match="frames 40:50 reach outside"):
        cut(x, frames, lost, 40, 50)
    with pytest.raises(HiatrackError, match="1 frame"):
        cut(x, np.r_[frames[:5], frames[10:]], lost, 14, 18)
    lost[3] = True
    with pytest.raises(HiatrackError, match="frame 13 is lost"):
        cut(x, frames, lost, 12, 15)


def _brute_k_medoids(D, K):
    best = min(itertools.combinations(range(len(D)), K),
               key=lambda meds: D[:, list(meds)].min(axis=1).sum())
    return np.array(best), D[:, list(best)].min(axis=1).sum()


@pytest.mark.parametrize("seed", range(6))
def test_k_medoids_finds_separated_clusters_and_is_a_local_optimum(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 4))
    centres = rng.uniform(-10, 10, (K, 2)) * 5
    pts = np.concatenate([c + rng.normal(0, 1, (int(rng.integers(2, 5)), 2)) for c in centres])
    D = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    res = k_medoids(D, K)
    meds, cost = _brute_k_medoids(D, K)
    assert res.cost == pytest.approx(cost)
    # random (unclustered) distances: no single swap improves the result
    E = rng.random((7, 7))
    E = E + E.T
    np.fill_diagonal(E, 0)
    r = k_medoids(E, 3)
    for m in r.medoids:
        for o in set(range(7)) - set(r.medoids):
            trial = [o if x == m else x for x in r.medoids]
            assert E[:, trial].min(axis=1).sum() >= r.cost - 1e-12
    assert np.array_equal(r.assignment[r.medoids], np.arange(3))
    with pytest.raises(HiatrackError, match="clusters"):
        k_medoids(E, 8)


def test_pattern_distances_and_warping():
    rng = np.random.default_rng(1)
    ref = smooth_random(rng, 20, 3, key_every=6)
    slow, fast = replay(ref, 0.75), replay(ref, 1.5)
    D = pattern_distances([ref, slow, fast])
    assert np.allclose(D, D.T) and np.all(np.diag(D) == 0) and np.all(D[~np.eye(3, dtype=bool)]
                                                                       > 0)
    warped = warp_to_reference(ref, slow)
    assert warped.shape == ref.shape
    assert np.abs(warped - ref).mean() < 0.02
    with pytest.raises(HiatrackError, match="differ too much"):
        pattern_distances([ref, ref[:5]])


def test_variance_weights_favour_the_consistent_dimension():
    rng = np.random.default_rng(2)
    ref = smooth_random(rng, 25, 3, key_every=8)
    members = []
    for _ in range(5):
        m = replay(ref, rng.uniform(0.8, 1.25))
        m[:, 2] += rng.normal(0, 0.15, len(m))          # dimension 2 is unreliable
        members.append(m)
    w = variance_weights(ref, [ref] + members)
    assert w.mean() == pytest.approx(1.0)
    assert w[2] < 0.5 * min(w[0], w[1])
    assert np.array_equal(variance_weights(ref, [ref]), np.ones(3))


def test_train_templates_with_clusters():
    rng = np.random.default_rng(3)
    a = smooth_random(rng, 16, 4, key_every=5)
    b = smooth_random(rng, 16, 4, key_every=5)
    pats = [replay(a, v) + rng.normal(0, 0.01, (len(replay(a, v)), 4)) for v in (0.8, 1, 1.2)]
    pats += [replay(b, v) + rng.normal(0, 0.01, (len(replay(b, v)), 4)) for v in (0.9, 1.1)]
    ts = train_templates(pats, "wave", SPEC4, n_clusters=2,
                         sources=[f"p{i}" for i in range(5)])
    assert [t.label for t in ts] == ["wave-1", "wave-2"]
    assert sorted(t.members for t in ts) == [2, 3]
    for t in ts:
        assert t.weights.mean() == pytest.approx(1.0)
        assert t.threshold >= suggested_threshold(t.features, t.weights)
    one = train_templates(pats[:1], "wave", SPEC4)
    assert one[0].label == "wave" and one[0].members == 1
    assert one[0].threshold == pytest.approx(0.5 * spread(pats[0]))


def test_template_checks():
    with pytest.raises(HiatrackError, match="label"):
        Template("a/b", np.zeros((3, 4)), SPEC4)
    with pytest.raises(HiatrackError, match="at least 2"):
        Template("a", np.zeros((1, 4)), SPEC4)
    with pytest.raises(HiatrackError, match="NaN"):
        Template("a", np.full((3, 4), np.nan), SPEC4)
    with pytest.raises(HiatrackError, match=r"\(M, 4\)"):
        Template("a", np.zeros((3, 2)), SPEC4)
    assert spread(np.ones((5, 2))) == 0.0
