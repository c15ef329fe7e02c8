"""The image-analysis pipeline of §3.5 on the bundled synthetic recordings:
the issue's acceptance figures (kept edges near the true occluding
contours, edge assignment against the renderer's labels), the debug
pictures, and the background loading."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.imaging.analysis import AnalysisConfig, analyze_view, scene_edges
from hiatrack.imaging.evaluation import assignment_accuracy, contour_recall, mask_iou
from tests.imaging.conftest import RECORDINGS, load_recording

FRAMES = (0, 9, 19)


@pytest.fixture(scope="module", params=RECORDINGS)
def analysed(request):
    """(recording, [(t, truth views, analyses)]) with the true pose as the
    prediction."""
    rec = load_recording(request.param)
    out = []
    for t in FRAMES:
        truth = rec.truth(t)
        analyses = [analyze_view(rec.frame(c, t), rec.backgrounds[c], predicted=truth[i],
                                 camera=c) for i, c in enumerate(rec.rig.names)]
        out.append((t, truth, analyses))
    return rec, out


def test_kept_edges_cover_the_true_occluding_contours(analysed):
    """Issue 4: at least 90 % of the true occluding-contour pixels within
    2 px of a kept edge pixel."""
    rec, frames = analysed
    hits = total = 0
    for _, truth, analyses in frames:
        for view, a in zip(truth, analyses):
            pts = np.concatenate([c for person in view.contours for c in person])
            r = contour_recall(pts, a.kept.points, view.labels.shape)
            hits += r * len(pts)
            total += len(pts)
    recall = hits / total
    print(f"{rec.name}: contour recall of the kept edges {recall:.3f}")
    assert recall >= 0.9


def test_edge_assignment_matches_the_renderer_labels(analysed):
    """Issue 4: edge assignment per unit at least 90 % correct when the
    prediction is the true pose."""
    rec, frames = analysed
    right = counted = 0
    for _, truth, analyses in frames:
        for view, a in zip(truth, analyses):
            acc, n = assignment_accuracy(a.kept.points, a.membership, view.labels)
            if n:
                right += acc * n
                counted += n
    accuracy = right / counted
    print(f"{rec.name}: edge assignment accuracy {accuracy:.3f} over {counted} pixels")
    assert accuracy >= 0.9


def test_filtering_removes_clutter_far_from_the_model(analysed):
    rec, frames = analysed
    for _, truth, analyses in frames:
        for view, a in zip(truth, analyses):
            assert len(a.kept.points) <= len(a.foreground_edges.points) <= len(a.edges.points)
            # kept edge pixels are near the person (the filter works on whole
            # segments, whose mean distance is below the threshold)
            from hiatrack.imaging.assign import segment_distances, unit_distance_maps

            model_map = unit_distance_maps(view).min(axis=(0, 1))
            assert np.all(segment_distances(a.kept, model_map)
                          < AnalysisConfig().filter_threshold_px)
            # each kept pixel is assigned to one or two units
            counts = a.membership.sum(axis=1)
            assert np.all((counts >= 1) & (counts <= 2))


def test_foreground_of_the_pipeline_matches_the_silhouette(analysed):
    rec, frames = analysed
    ious = [mask_iou(a.foreground.mask, view.labels > 0)
            for _, truth, analyses in frames for view, a in zip(truth, analyses)]
    assert np.mean(ious) >= 0.9


def test_scene_edges_for_scoring(analysed):
    rec, frames = analysed
    _, truth, analyses = frames[0]
    scene = scene_edges(analyses)
    assert scene.n_cameras == len(analyses)
    for c, a in enumerate(analyses):
        for k in range(a.n_people):
            for u in range(5):
                np.testing.assert_array_equal(scene.points[c][k][u], a.unit_points(k, u))


def test_without_prediction_every_foreground_edge_is_kept():
    rec = load_recording("turn-walk")
    c = rec.rig.names[0]
    a = analyze_view(rec.frame(c, 0), rec.backgrounds[c], camera=c)
    assert a.n_people == 0 and a.membership.shape == (len(a.kept.points), 0)
    np.testing.assert_array_equal(a.kept.points, a.foreground_edges.points)
    with pytest.raises(HiatrackError, match="prediction"):
        scene_edges([a])


def test_reassign_equals_a_fresh_analysis_with_that_prediction():
    from hiatrack.imaging.analysis import reassign

    rec = load_recording("turn-walk")
    c = rec.rig.names[1]
    first = analyze_view(rec.frame(c, 5), rec.backgrounds[c], predicted=rec.truth(0)[1],
                         camera=c)
    again = reassign(first, rec.truth(5)[1])
    fresh = analyze_view(rec.frame(c, 5), rec.backgrounds[c], predicted=rec.truth(5)[1],
                         camera=c)
    np.testing.assert_array_equal(again.kept.points, fresh.kept.points)
    np.testing.assert_array_equal(again.membership, fresh.membership)
    assert again.foreground is first.foreground and again.edges is first.edges
    # a worse prediction assigns worse
    a0, _ = assignment_accuracy(first.kept.points, first.membership, rec.truth(5)[1].labels)
    a5, _ = assignment_accuracy(again.kept.points, again.membership, rec.truth(5)[1].labels)
    assert a5 > a0


def test_size_mismatch_names_the_camera():
    img = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(HiatrackError, match="'LEFT'"):
        analyze_view(img, np.zeros((20, 31, 3), np.uint8), camera="LEFT")


def test_config_rejects_bad_values():
    with pytest.raises(HiatrackError, match="assignment_ratio"):
        AnalysisConfig(assignment_ratio=0)
    with pytest.raises(HiatrackError, match="min_segment_length"):
        AnalysisConfig(min_segment_length=0)


def test_debug_pictures_are_written(tmp_path):
    from hiatrack.actions.image_analysis import write_debug_pictures
    from hiatrack.imaging.axis import robust_axis
    from hiatrack.imaging.debug import UNIT_COLORS_BGR, debug_pictures
    from hiatrack.io.frames import read_image

    rec = load_recording("two-elbow-rotation")
    c = rec.rig.names[0]
    truth = rec.truth(0)[0]
    a = analyze_view(rec.frame(c, 0), rec.backgrounds[c], predicted=truth, camera=c)
    fit = robust_axis(a.foreground.mask, rng=0)
    pics = debug_pictures(rec.frame(c, 0), a, predicted=truth, axis_fit=fit)
    assert list(pics)[:5] == ["original", "edges", "foreground_edges", "axis", "assignment"]
    assert {f"unit_{u}" for u in ("torso_head", "l_arm", "r_arm", "l_leg", "r_leg")} <= set(pics)
    # the assignment picture colours every assigned pixel by its unit
    pts = a.kept.points[a.membership.sum(axis=1) == 1]
    unit = np.argmax(a.membership[a.membership.sum(axis=1) == 1], axis=1)
    np.testing.assert_array_equal(pics["assignment"][pts[:, 1], pts[:, 0]],
                                  UNIT_COLORS_BGR[unit])
    files = write_debug_pictures(tmp_path, 0, c, pics)
    assert files[0] == tmp_path / "000000" / f"{c}_original.png"
    np.testing.assert_array_equal(read_image(files[1]), pics["edges"])


def test_backgrounds_are_read_or_estimated(tmp_path):
    import shutil

    from hiatrack.actions.image_analysis import load_backgrounds
    from hiatrack.io.recording import open_recording

    src = load_recording("turn-walk").root
    layout = open_recording(src)
    read = load_backgrounds(layout)
    assert read.estimated == () and read.message() is None
    copy = tmp_path / "rec"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("ground_truth"))
    (copy / "background" / "FRONT.png").unlink()
    est = load_backgrounds(open_recording(copy), n_samples=9)
    assert est.estimated == ("FRONT",) and "FRONT" in est.message()
    np.testing.assert_array_equal(est.images["RIGHT"], read.images["RIGHT"])
    # the estimate is the median of 9 frames spread over the recording: the
    # empty room except where the person stays most of the time
    from hiatrack.imaging.foreground import estimate_background, sample_frame_indices

    frames = [load_recording("turn-walk").frame("FRONT", int(t))
              for t in sample_frame_indices(layout.n_frames, 9)]
    np.testing.assert_array_equal(est.images["FRONT"], estimate_background(frames,
                                                                            n_samples=None))
    diff = np.abs(est.images["FRONT"].astype(int) - read.images["FRONT"].astype(int)).max(axis=2)
    assert np.mean(diff > 30) < 0.05
