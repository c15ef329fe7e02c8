"""Edge detection, linking and constant-curvature grouping (§3.5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.imaging.edges import (
    EdgeSegments,
    canny_thresholds,
    detect_edges,
    gradient_magnitude,
    link_edges,
    split_constant_curvature,
    thin_edges,
)


# --------------------------------------------------------------------------
# Helpers: independent (slow, obvious) versions of what the module computes
def dilate3(mask):
    """Pixels within 1 px (Chebyshev) of ``mask``."""
    return cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def neighbour_count(mask):
    """(H, W) int: set 8-neighbours of every pixel."""
    m = mask.astype(np.int32)
    return cv2.filter2D(m.astype(np.float32), -1, np.ones((3, 3), np.float32),
                        borderType=cv2.BORDER_CONSTANT).astype(np.int32) - m


def components(cells, adjacent):
    """Connected components of a set of cells under ``adjacent``."""
    cells, out = set(cells), []
    while cells:
        todo, comp = [cells.pop()], set()
        while todo:
            c = todo.pop()
            comp.add(c)
            near = {d for d in cells if adjacent(c, d)}
            cells -= near
            todo.extend(near)
        out.append(comp)
    return out


def is_simple(patch):
    """Deleting the centre of a 3 x 3 patch keeps the topology: one
    8-component of foreground around it, one 4-component of background
    4-adjacent to it (the definition, by search)."""
    ring = [(r, c) for r in range(3) for c in range(3) if (r, c) != (1, 1)]
    fg = [p for p in ring if patch[p]]
    bg = [p for p in ring if not patch[p]]
    n_fg = len(components(fg, lambda a, b: max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1))
    bg_comps = components(bg, lambda a, b: abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1)
    n_bg = sum(any(abs(r - 1) + abs(c - 1) == 1 for r, c in comp) for comp in bg_comps)
    return n_fg == 1 and n_bg == 1


def n_components(mask, connectivity):
    return cv2.connectedComponents(mask.astype(np.uint8), connectivity=connectivity)[0] - 1


def topology(mask):
    """(8-components of the pixels, 4-components of the padded background)."""
    padded = np.pad(mask, 1)
    return n_components(padded, 8), n_components(~padded, 4)


def check_chains(segments):
    """Every segment is an 8-connected chain in order, every pixel once."""
    pts = segments.points.astype(np.int64)
    flat = pts[:, 1] * segments.shape[1] + pts[:, 0]
    assert len(np.unique(flat)) == len(flat), "a pixel appears twice"
    for s in range(segments.n_segments):
        chain = segments.segment(s).astype(np.int64)
        if len(chain) > 1:
            steps = np.abs(np.diff(chain, axis=0)).max(axis=1)
            assert np.all(steps == 1), f"segment {s} is not 8-connected in order"
        if segments.closed[s]:
            assert np.abs(chain[0] - chain[-1]).max() == 1


def drawn_shapes(rng=None):
    """A filled rectangle and a filled circle on a flat grey image; with
    ``rng`` the recordings' blur (0.7 px) and noise (σ = 2)."""
    img = np.full((120, 160), 100, np.uint8)
    rect = np.zeros(img.shape, np.uint8)
    rect[20:60, 15:70] = 1
    circle = np.zeros(img.shape, np.uint8)
    cv2.circle(circle, (115, 70), 30, 1, -1)
    img[rect > 0] = 200
    img[circle > 0] = 30
    if rng is not None:
        img = cv2.GaussianBlur(img.astype(np.float64), (0, 0), 0.7)
        img = np.clip(np.round(img + rng.normal(0, 2, img.shape)), 0, 255).astype(np.uint8)
    erode4 = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
    boundary = np.zeros(img.shape, bool)
    for region in (rect, circle):
        boundary |= (region > 0) & ~(cv2.erode(region, erode4) > 0)
    return img, boundary


def drawn_curve(points_xy, shape=(200, 200), closed=False):
    """One 1-px-wide 8-connected curve through ``points_xy``, linked."""
    img = np.zeros(shape, np.uint8)
    cv2.polylines(img, [np.round(np.asarray(points_xy)).astype(np.int32)], closed, 255, 1,
                  lineType=cv2.LINE_8)
    segments = link_edges(img > 0, min_length=1)
    assert segments.n_segments == 1
    return segments


def arc(centre, radius, a0_deg, a1_deg, n=400):
    a = np.deg2rad(np.linspace(a0_deg, a1_deg, n))
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], axis=1)


@pytest.fixture(scope="module")
def frame_edges():
    from tests.imaging.conftest import load_recording

    rec = load_recording("turn-walk")
    image = rec.frame("FRONT", 10)
    return image, detect_edges(image)


# --------------------------------------------------------------------------
# Thresholds and detection
def test_thresholds_of_a_known_gradient():
    # A ramp of 4 grey levels per pixel: the Sobel magnitude is 8 * 4 = 32
    # everywhere but the replicated left and right columns (4 * 4 = 16).
    ramp = np.tile(np.arange(60, dtype=np.float64) * 4, (40, 1)).astype(np.uint8)
    assert np.allclose(gradient_magnitude(ramp, blur_sigma=0)[:, 1:-1], 32)
    low, high = canny_thresholds(ramp, blur_sigma=0)
    assert high == pytest.approx(32) and low == pytest.approx(0.4 * 32)
    low, high = canny_thresholds(ramp, blur_sigma=0, percentile=1, low_ratio=0.5, min_high=0)
    assert high == pytest.approx(16) and low == pytest.approx(8)
    # a flat image: the floor
    assert canny_thresholds(np.full((30, 30), 7, np.uint8)) == pytest.approx((8.0, 20.0))


def test_colour_gradient_is_the_largest_channel():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    per_channel = [gradient_magnitude(img[:, :, c], blur_sigma=0.8) for c in range(3)]
    np.testing.assert_allclose(gradient_magnitude(img, blur_sigma=0.8),
                               np.max(per_channel, axis=0), rtol=1e-6)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    np.testing.assert_allclose(gradient_magnitude(img, colour=False), gradient_magnitude(grey))


def test_thresholds_on_the_recordings_are_sensible(frame_edges):
    image, edges = frame_edges
    low, high = canny_thresholds(image)
    assert low == pytest.approx(0.4 * high)
    assert 60 < high < 200  # well above noise (σ = 2 → gradient ~ 10), below outlines
    assert 0.02 < edges.mean() < 0.12


@pytest.mark.parametrize("noisy", [False, True])
def test_edges_lie_on_the_true_boundary(noisy):
    img, boundary = drawn_shapes(np.random.default_rng(0) if noisy else None)
    for image in (img, cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)):
        edges = detect_edges(image)
        assert edges.shape == img.shape and edges.dtype == bool
        assert np.all(dilate3(boundary)[edges]), "an edge pixel off the boundary"
        assert np.all(dilate3(edges)[boundary]), "a boundary pixel without an edge"


def test_colour_finds_an_outline_that_grey_loses():
    # Red on a grey of the same brightness: grey 0.299 * 200 = 59.8.
    img = np.full((60, 80, 3), 60, np.uint8)
    img[15:45, 20:60] = (0, 0, 200)
    boundary = np.zeros(img.shape[:2], bool)
    boundary[15:45, 20:60] = True
    boundary[16:44, 21:59] = False
    colour = detect_edges(img)
    assert np.all(dilate3(colour)[boundary]) and np.all(dilate3(boundary)[colour])
    assert not detect_edges(img, colour=False).any()


def test_given_thresholds_and_bad_input():
    img, _ = drawn_shapes()
    # thresholds above every gradient: nothing; zero: the outlines still thin
    assert not detect_edges(img, low=5000, high=6000).any()
    assert detect_edges(img, low=0, high=0).any()
    assert not detect_edges(np.zeros((20, 20), np.uint8)).any()
    with pytest.raises(HiatrackError, match="uint8"):
        detect_edges(img.astype(np.float32))
    with pytest.raises(HiatrackError, match="shape"):
        detect_edges(np.zeros((10, 10, 4), np.uint8))
    with pytest.raises(HiatrackError, match="both"):
        detect_edges(img, low=10)
    with pytest.raises(HiatrackError, match="low <= high"):
        detect_edges(img, low=30, high=10)
    with pytest.raises(HiatrackError, match="blur_sigma"):
        detect_edges(img, blur_sigma=-1)
    with pytest.raises(HiatrackError, match="percentile"):
        canny_thresholds(img, percentile=100)
    with pytest.raises(HiatrackError, match="low_ratio"):
        canny_thresholds(img, low_ratio=0)


# --------------------------------------------------------------------------
# Thinning and linking
def test_simple_point_table_equals_the_definition():
    from hiatrack.imaging.edges import _NEIGHBOURS, _REMOVABLE

    for code in range(256):
        patch = np.zeros((3, 3), bool)
        patch[1, 1] = True
        for k, (dx, dy) in enumerate(_NEIGHBOURS):
            patch[1 + dy, 1 + dx] = bool(code >> k & 1)
        degree = patch.sum() - 1
        assert _REMOVABLE[code] == (is_simple(patch) and degree >= 2), code


def random_blobs(seed, shape=(60, 80)):
    rng = np.random.default_rng(seed)
    field = cv2.GaussianBlur(rng.normal(size=shape), (0, 0), 2.0)
    return field > np.quantile(field, 0.6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_thinning_keeps_topology_and_leaves_no_simple_point(seed):
    blobs = random_blobs(seed)
    for edges in (blobs, cv2.Canny(blobs.astype(np.uint8) * 255, 50, 100) > 0):
        thin = thin_edges(edges)
        assert not np.any(thin & ~edges)
        assert topology(thin) == topology(edges)
        padded = np.pad(thin, 1)
        ys, xs = np.nonzero(padded)
        for y, x in zip(ys, xs):
            patch = padded[y - 1:y + 2, x - 1:x + 2]
            assert not (patch.sum() >= 3 and is_simple(patch)), (x - 1, y - 1)


def test_thinning_removes_staircase_corners_only():
    # A 1-px staircase whose corners touch diagonally: corners go, the
    # diagonal path stays, and so does a plain 8-connected diagonal line.
    img = np.zeros((12, 12), bool)
    for i in range(5):
        img[2 + i, 2 + i] = img[2 + i, 3 + i] = True
    thin = thin_edges(img)
    assert thin.sum() == 6 and n_components(thin, 8) == 1
    assert neighbour_count(thin)[thin].max() <= 2
    line = np.eye(10, dtype=bool)
    np.testing.assert_array_equal(thin_edges(line), line)


def linking_cases():
    img, _ = drawn_shapes(np.random.default_rng(5))
    yield detect_edges(img)
    yield random_blobs(7)
    yield cv2.Canny(random_blobs(8).astype(np.uint8) * 255, 50, 100) > 0


def test_linking_of_shapes_blobs_and_a_recording(frame_edges):
    for edges in [*linking_cases(), frame_edges[1]]:
        thin = thin_edges(edges)
        remaining = thin & ~(neighbour_count(thin) > 2)
        segments = link_edges(edges, min_length=1)
        check_chains(segments)
        # every non-junction pixel of the thinned edges exactly once
        np.testing.assert_array_equal(segments.mask(), remaining)
        assert len(segments.points) == remaining.sum()
        # a segment is one 8-connected piece, whole
        n, labels = cv2.connectedComponents(remaining.astype(np.uint8), connectivity=8)
        assert segments.n_segments == n - 1
        sizes = np.bincount(labels[remaining])
        count = neighbour_count(remaining)
        for s in range(segments.n_segments):
            chain = segments.segment(s)
            lab = labels[chain[:, 1], chain[:, 0]]
            assert np.all(lab == lab[0]) and sizes[lab[0]] == len(chain)
            deg = count[chain[:, 1], chain[:, 0]]
            if segments.closed[s]:
                assert np.all(deg == 2)
            elif len(chain) > 1:  # a path from one end to the other
                assert deg[0] == 1 and deg[-1] == 1 and np.all(deg[1:-1] == 2)
        # tiny pieces dropped, nothing else
        long = link_edges(edges, min_length=10)
        check_chains(long)
        assert long.lengths.min() >= 10
        big = np.isin(labels, np.flatnonzero(sizes >= 10)) & remaining
        np.testing.assert_array_equal(long.mask(), big)


def test_linking_the_drawn_shapes_gives_two_loops():
    img, boundary = drawn_shapes(np.random.default_rng(0))
    segments = link_edges(detect_edges(img))
    assert segments.n_segments == 2 and segments.closed.all()
    assert np.all(dilate3(boundary)[segments.mask()])
    assert np.all(dilate3(segments.mask())[boundary])


def test_linking_degenerate_input():
    empty = link_edges(np.zeros((5, 7), bool))
    assert empty.n_segments == 0 and empty.points.shape == (0, 2) and empty.shape == (5, 7)
    one = np.zeros((5, 7), bool)
    one[2, 3] = True
    assert link_edges(one).n_segments == 0
    single = link_edges(one, min_length=1)
    assert single.n_segments == 1 and single.points.tolist() == [[3, 2]]
    # pixels on the image border are linked too
    border = np.zeros((6, 9), bool)
    border[0, :] = True
    chain = link_edges(border).segment(0)
    assert sorted(chain[:, 0].tolist()) == list(range(9)) and np.all(chain[:, 1] == 0)
    assert abs(int(chain[0, 0]) - int(chain[-1, 0])) == 8
    with pytest.raises(HiatrackError, match="bool"):
        link_edges(np.zeros((5, 5), np.uint8))
    with pytest.raises(HiatrackError, match="min_length"):
        link_edges(one, min_length=0)


# --------------------------------------------------------------------------
# EdgeSegments
def masked_reference(segments, mask, min_length):
    """masked() by walking every chain in Python."""
    pieces, closed = [], []
    for s in range(segments.n_segments):
        chain = [tuple(p) for p in segments.segment(s)]
        inside = [bool(mask[y, x]) for x, y in chain]
        if all(inside):
            pieces.append(chain)
            closed.append(bool(segments.closed[s]))
            continue
        if segments.closed[s]:
            r = inside.index(False)
            chain, inside = chain[r:] + chain[:r], inside[r:] + inside[:r]
        run = []
        for p, ok in zip(chain + [None], inside + [False]):
            if ok:
                run.append(p)
            elif run:
                pieces.append(run)
                closed.append(False)
                run = []
    keep = [len(p) >= min_length for p in pieces]
    return [p for p, k in zip(pieces, keep) if k], [c for c, k in zip(closed, keep) if k]


def test_masked_splits_a_line_at_a_hole():
    img = np.zeros((40, 100), bool)
    img[20, 10:90] = True
    line = link_edges(img)
    assert line.n_segments == 1 and len(line.points) == 80
    mask = np.ones(img.shape, bool)
    mask[:, 40:50] = False
    cut = line.masked(mask)
    assert cut.n_segments == 2 and not cut.closed.any()
    xs = [sorted(cut.segment(s)[:, 0].tolist()) for s in range(2)]
    assert sorted(xs) == [list(range(10, 40)), list(range(50, 90))]
    check_chains(cut)
    # in the direction of the original chain
    forward = line.points[-1, 0] > line.points[0, 0]
    assert (cut.segment(0)[0, 0] < cut.segment(1)[0, 0]) == forward
    only_long = line.masked(mask, min_length=35)
    assert only_long.n_segments == 1 and only_long.segment(0)[:, 0].min() == 50


def test_masked_opens_a_loop():
    img = np.zeros((100, 100), np.uint8)
    cv2.circle(img, (50, 50), 30, 255, 1)
    loop = link_edges(img > 0)
    assert loop.n_segments == 1 and loop.closed[0]
    pts = loop.points
    assert np.array_equal(loop.masked(np.ones((100, 100), bool)).points, pts)
    one_hole = np.ones((100, 100), bool)
    one_hole[40:60, 70:] = False          # cuts the right of the circle
    cut = loop.masked(one_hole)
    assert cut.n_segments == 1 and not cut.closed[0]
    check_chains(cut)
    assert len(cut.points) == one_hole[pts[:, 1], pts[:, 0]].sum()
    two_holes = one_hole.copy()
    two_holes[40:60, :30] = False         # and the left
    cut = loop.masked(two_holes)
    assert cut.n_segments == 2 and not cut.closed.any()
    check_chains(cut)


def test_masked_equals_the_reference_on_a_recording(frame_edges):
    from tests.imaging.conftest import load_recording

    segments = link_edges(frame_edges[1], min_length=1)
    rec = load_recording("turn-walk")
    view = rec.truth(10)[0]
    foreground = cv2.dilate((view.labels > 0).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    rng = np.random.default_rng(2)
    speckled = rng.random(foreground.shape) < 0.9
    for mask in (foreground, speckled):
        for min_length in (1, 4):
            got = segments.masked(mask, min_length=min_length)
            pieces, closed = masked_reference(segments, mask, min_length)
            assert got.n_segments == len(pieces)
            for s, piece in enumerate(pieces):
                assert [tuple(p) for p in got.segment(s)] == piece
            np.testing.assert_array_equal(got.closed, closed)
            check_chains(got)


def test_segment_accessors(frame_edges):
    segments = link_edges(frame_edges[1])
    S = segments.n_segments
    assert S > 10 and segments.offsets[0] == 0 and segments.offsets[-1] == len(segments.points)
    np.testing.assert_array_equal(segments.lengths, [len(segments.segment(s)) for s in range(S)])
    np.testing.assert_array_equal(segments.segment(-1), segments.segment(S - 1))
    index = segments.segment_index
    labels = segments.label_image()
    assert labels.dtype == np.int32 and labels.max() == S
    np.testing.assert_array_equal(labels[segments.points[:, 1], segments.points[:, 0]], index + 1)
    np.testing.assert_array_equal(labels > 0, segments.mask())
    keep = segments.lengths > np.median(segments.lengths)
    chosen = segments.select(keep)
    assert chosen.n_segments == keep.sum()
    for k, s in enumerate(np.flatnonzero(keep)):
        np.testing.assert_array_equal(chosen.segment(k), segments.segment(s))
    np.testing.assert_array_equal(chosen.closed, segments.closed[keep])
    assert segments.select(np.zeros(S, bool)).n_segments == 0
    with pytest.raises(ValueError):
        segments.points[0, 0] = 1     # read-only
    with pytest.raises(HiatrackError, match="out of range"):
        segments.segment(S)
    with pytest.raises(HiatrackError, match="select"):
        segments.select(np.ones(S + 1, bool))
    with pytest.raises(HiatrackError, match="mask"):
        segments.masked(np.ones((3, 3), bool))


def test_edge_segments_validates():
    pts = np.array([[0, 0], [1, 0], [2, 1]])
    ok = EdgeSegments((4, 4), pts, [0, 1, 3], [False, False])
    assert ok.points.dtype == np.int32 and ok.offsets.dtype == np.int64
    with pytest.raises(HiatrackError, match="offsets"):
        EdgeSegments((4, 4), pts, [0, 2], [False])
    with pytest.raises(HiatrackError, match="offsets"):
        EdgeSegments((4, 4), pts, [0, 0, 3], [False, False])
    with pytest.raises(HiatrackError, match="outside"):
        EdgeSegments((2, 2), pts, [0, 3], [False])
    with pytest.raises(HiatrackError, match="closed"):
        EdgeSegments((4, 4), pts, [0, 3], [False, True])


# --------------------------------------------------------------------------
# Constant-curvature grouping
def split(segments, **kwargs):
    pieces = split_constant_curvature(segments, **kwargs)
    check_chains(pieces)
    assert not np.any(pieces.mask() & ~segments.mask())
    return pieces


@pytest.mark.parametrize("angle_deg", [0, 10, 27, 45, 63, 90, 118, 161])
def test_a_straight_line_is_one_piece(angle_deg):
    d = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    line = drawn_curve([(100, 100.3) - 85 * d, (100, 100.3) + 85 * d])
    pieces = split(line)
    assert pieces.n_segments == 1
    np.testing.assert_array_equal(pieces.points, line.points)


@pytest.mark.parametrize("radius", [6, 12, 25, 50, 90])
def test_a_full_circle_is_one_piece(radius):
    img = np.zeros((200, 200), np.uint8)
    cv2.circle(img, (100, 100), radius, 255, 1)
    circle = link_edges(img > 0)
    assert circle.n_segments == 1 and circle.closed[0]
    pieces = split(circle)
    assert pieces.n_segments == 1 and pieces.closed[0]
    np.testing.assert_array_equal(pieces.points, circle.points)
    # a tolerance below the pixel grid's noise splits it
    if radius >= 25:
        assert split(circle, tolerance_deg=1.0, min_length=1).n_segments > 1


def test_a_polyline_corner_splits():
    corner = drawn_curve([(20, 20), (20, 150), (160, 150)])
    pieces = split(corner)
    assert pieces.n_segments == 2
    lengths = sorted(pieces.lengths)
    assert abs(lengths[0] - 130) <= 2 and abs(lengths[1] - 140) <= 2
    # each piece is one arm: straight, on its own line
    for s in range(2):
        p = pieces.segment(s)
        assert np.ptp(p[:, 0]) <= 1 or np.ptp(p[:, 1]) <= 1
    assert split(corner, tolerance_deg=60).n_segments == 1
    v = drawn_curve([(20, 20), (100, 150), (180, 20)])  # a 60° corner
    assert split(v).n_segments == 2


@pytest.mark.parametrize("radius", [15, 30])
def test_an_l_joined_to_an_arc_gives_three_pieces(radius):
    # horizontal arm, 90° corner, vertical arm, then a circular arc going on
    # from the vertical arm without a kink (only the curvature jumps)
    top = np.array([[20.0, 20.0], [100.0, 20.0]])
    down = np.array([[100.0, 20.0], [100.0, 90.0]])
    bend = arc((100.0 - radius, 90.0), radius, 0, 180)
    chain = drawn_curve(np.vstack([top, down, bend]))
    pieces = split(chain)
    assert pieces.n_segments == 3
    np.testing.assert_array_equal(pieces.points, chain.points)  # cut, nothing lost


@pytest.mark.parametrize("radius", [15, 40])
def test_a_u_keeps_its_arc_whole(radius):
    # line, half circle, line: a top-down split cuts the arc in the middle;
    # merging puts it back together
    line = np.stack([np.linspace(20, 100, 100), np.full(100, 30.0)], axis=1)
    u = np.vstack([line, arc((100, 30 + radius), radius, -90, 90), line[::-1] + [0, 2 * radius]])
    pieces = split(drawn_curve(u))
    assert pieces.n_segments == 3
    # the middle piece is the arc: an 8-connected half circle has about
    # 2 sqrt(2) r pixels
    assert abs(pieces.lengths[1] - 2 * np.sqrt(2) * radius) < 0.15 * 2 * np.sqrt(2) * radius


def test_a_rectangle_outline_gives_its_four_sides():
    img = np.zeros((200, 200), np.uint8)
    cv2.rectangle(img, (30, 40), (150, 160), 255, 1)
    loop = link_edges(img > 0)
    assert loop.closed[0]
    pieces = split(loop)
    assert pieces.n_segments == 4 and not pieces.closed.any()
    assert np.all(np.abs(pieces.lengths - 120) <= 3)


def test_split_of_recording_edges_keeps_order_and_pixels(frame_edges):
    segments = link_edges(frame_edges[1])
    pieces = split(segments)
    assert pieces.n_segments > segments.n_segments
    # no split leaves a piece under min_length: every pixel stays
    assert pieces.lengths.min() >= 5
    np.testing.assert_array_equal(pieces.mask(), segments.mask())
    # pieces are runs of their chains: each piece's pixels belong to one chain
    labels = segments.label_image()
    for s in range(pieces.n_segments):
        p = pieces.segment(s)
        assert len(np.unique(labels[p[:, 1], p[:, 0]])) == 1


def test_split_within_a_mask_splits_only_the_chains_that_reach_it(frame_edges):
    """``within``: the chains that reach the mask get the pieces they get
    without it, the others stay whole, and masking gives the same pieces."""
    segments = link_edges(frame_edges[1])
    h, w = segments.shape
    mask = np.zeros((h, w), bool)
    mask[h // 4:3 * h // 4, w // 3:2 * w // 3] = True
    full = split(segments)
    part = split(segments, within=mask)
    reach = [bool(mask[p[:, 1], p[:, 0]].any()) for p in map(segments.segment, range(
        segments.n_segments))]
    assert 0 < sum(reach) < len(reach)
    labels = segments.label_image()

    def by_chain(pieces):
        out = {}
        for k in range(pieces.n_segments):
            p = pieces.segment(k)
            out.setdefault(int(labels[p[0, 1], p[0, 0]]) - 1, []).append(p)
        return out

    got, want = by_chain(part), by_chain(full)
    for chain, hit in enumerate(reach):
        if hit:
            assert len(got[chain]) == len(want[chain])
            for a, b in zip(got[chain], want[chain]):
                np.testing.assert_array_equal(a, b)
        else:
            assert len(got[chain]) == 1
            assert set(map(tuple, got[chain][0])) == set(map(tuple, segments.segment(chain)))
    a, b = part.masked(mask, min_length=5), full.masked(mask, min_length=5)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.closed, b.closed)
    with pytest.raises(HiatrackError, match="within"):
        split(segments, within=mask[1:])


def test_split_degenerate_input():
    empty = EdgeSegments.empty((10, 10))
    assert split_constant_curvature(empty).n_segments == 0
    tiny = EdgeSegments((10, 10), [[1, 1], [2, 2]], [0, 2], [False])
    assert split_constant_curvature(tiny, min_length=1).n_segments == 1
    assert split_constant_curvature(tiny, min_length=3).n_segments == 0
    with pytest.raises(HiatrackError, match="tolerance"):
        split_constant_curvature(tiny, tolerance_deg=0)
    with pytest.raises(HiatrackError, match="smoothing"):
        split_constant_curvature(tiny, smoothing_px=-1)


# --------------------------------------------------------------------------
# The bundled recordings
def contour_recall(edges, contour_px, within_px=2.0):
    """Share of the contour pixels within ``within_px`` of an edge pixel."""
    distance = cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
    return distance[contour_px[:, 1], contour_px[:, 0]] <= within_px


def test_edges_cover_the_true_occluding_contours(recording, record_property):
    near_edges, near_links = [], []
    T = recording.n_frames
    for t in (0, T // 2, T - 1):
        for view in recording.truth(t):
            contour = np.concatenate(view.contours[0]).reshape(-1, 2)
            edges = detect_edges(recording.frame(view.camera, t))
            near_edges.append(contour_recall(edges, contour))
            near_links.append(contour_recall(link_edges(edges).mask(), contour))
    edge_recall = np.concatenate(near_edges).mean()
    link_recall = np.concatenate(near_links).mean()
    record_property("edge_recall", float(edge_recall))
    record_property("linked_recall", float(link_recall))
    print(f"{recording.name}: {edge_recall:.3f} of the contour pixels within 2 px of an edge, "
          f"{link_recall:.3f} of a linked segment")
    assert edge_recall >= 0.90
    assert link_recall >= 0.85


@pytest.mark.parametrize("sigma", [1.0, 3.0])
def test_compiled_continued_coordinates_equal_numpy(sigma, monkeypatch):
    """The tangent angles' continued chain windows (reflected past an open
    chain's ends, wrapped around a loop) are the same with the compiled
    kernel and with numpy, chains shorter than the window included."""
    from hiatrack import compiled
    from hiatrack.imaging import edges

    if compiled.load_kernels("hiatrack.imaging._kernels") is None:
        pytest.skip("numba not available")
    rng = np.random.default_rng(3)
    lengths = np.array([1, 2, 3, 5, 9, 20, 41, 4, 7])
    points = rng.integers(0, 300, (lengths.sum(), 2))
    segs = EdgeSegments((300, 300), points, np.concatenate([[0], np.cumsum(lengths)]),
                        np.arange(len(lengths)) % 2 == 1)
    radius = max(1, int(np.ceil(3 * sigma)))
    shifts = np.arange(-radius, radius + 1)
    pts = segs.points.astype(np.float64)
    got = edges._continued(pts, segs, segs.segment_index, radius, shifts)
    real = compiled.load_kernels
    monkeypatch.setattr(compiled, "load_kernels",
                        lambda m: None if m == "hiatrack.imaging._kernels" else real(m))
    want = edges._continued(pts, segs, segs.segment_index, radius, shifts)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    theta, arc = edges._tangent_angles(segs, sigma)
    monkeypatch.setattr(compiled, "load_kernels", real)
    theta2, arc2 = edges._tangent_angles(segs, sigma)
    np.testing.assert_array_equal(theta, theta2)
    np.testing.assert_array_equal(arc, arc2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_thinning_equals_numpy(seed, monkeypatch):
    """The compiled thinning passes delete the same pixels as the numpy
    ones (blobs and Canny edges)."""
    from hiatrack import compiled
    from hiatrack.imaging import edges as edges_module

    if compiled.load_kernels("hiatrack.imaging._kernels") is None:
        pytest.skip("numba not available")
    blobs = random_blobs(seed)
    real = compiled.load_kernels

    def numpy_only(module):
        return None if module == "hiatrack.imaging._kernels" else real(module)

    for edges in (blobs, cv2.Canny(blobs.astype(np.uint8) * 255, 50, 100) > 0):
        got_image, got_index = edges_module._thin(edges)
        monkeypatch.setattr(compiled, "load_kernels", numpy_only)
        want_image, want_index = edges_module._thin(edges)
        monkeypatch.setattr(compiled, "load_kernels", real)
        np.testing.assert_array_equal(got_image, want_image)
        np.testing.assert_array_equal(got_index, want_index)
