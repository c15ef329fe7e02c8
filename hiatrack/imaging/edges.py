"""Scene edges: detection, linking, constant-curvature segments (§3.5).

"The image analysis component applies an edge detector to the images,
performs linking, and groups the edges into constant curvature segments"
(dissertation §3.5). The segments are what the later steps filter (the
foreground mask of background subtraction, the directed chamfer distance to
the predicted model contours) and what the scene chamfer images of §3.4
(eq. 3.8-3.10) are computed from.

* :func:`detect_edges` — Canny (L2 gradient) on the lightly blurred image;
  for colour images the gradient of the channel with the largest gradient at
  each pixel, so that a red sleeve on a grey wall of the same brightness
  still has an outline. Thresholds from :func:`canny_thresholds`, a
  percentile rule on the image's own gradient magnitudes.
* :func:`link_edges` — thinning to 1-px-wide 8-connected curves (removal of
  simple points), removal of junction pixels (more than two 8-neighbours),
  then each remaining 8-connected piece is a simple path or a closed loop;
  ``cv2.findContours`` traces it (a 1-px-wide open curve is traced there and
  back, a loop once) and the trace is cut into the ordered chain. No Python
  loop runs over pixels; one runs over the traced pieces, to collect them.
* :func:`split_constant_curvature` — the optional grouping into pieces of
  constant curvature: the smoothed tangent angle is a linear function of arc
  length along a straight line (slope 0) or a circular arc (slope 1/r), so a
  chain is split recursively, at the best two-line fit of angle against arc
  length, until one straight-line fit explains each piece within a
  tolerance.

The result is :class:`EdgeSegments`: every edge pixel once, segment by
segment, each segment's pixels in order along its curve.

Pixel convention (``docs/conventions.md``): points are ``(x, y)``, x right,
y down, origin at the centre of the top-left pixel; images are indexed
``[row, col] = [y, x]``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError

#: 8-neighbour offsets (dx, dy), counter-clockwise on screen from east
#: (y points down, so "north" is dy = -1): E, NE, N, NW, W, SW, S, SE. Bit k
#: of a neighbourhood code is neighbour k.
_NEIGHBOURS = np.array([(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)])


def _neighbourhood_tables() -> tuple[np.ndarray, np.ndarray]:
    """Look-up tables over the 256 8-neighbourhood codes.

    Returns
    -------
    removable : (256,) bool
        The centre pixel is a *simple* point (Yokoi's 8-connectivity number
        is 1: deleting it changes neither the number of 8-connected
        foreground components nor of 4-connected background components) and
        it is not an end (it has at least two neighbours).
    degree : (256,) uint8
        Number of set neighbours.
    """
    codes = np.arange(256)
    bits = (codes[:, None] >> np.arange(8)) & 1  # (256, 8), neighbour k
    background = 1 - bits
    # Yokoi: N8 = sum over the 4-neighbours k = 0, 2, 4, 6 of
    #   x̄_k - x̄_k x̄_(k+1) x̄_(k+2)   (indices mod 8).
    k = np.array([0, 2, 4, 6])
    n8 = (background[:, k]
          - background[:, k] * background[:, (k + 1) % 8] * background[:, (k + 2) % 8]).sum(1)
    degree = bits.sum(1)
    removable = (n8 == 1) & (degree >= 2)
    return removable, degree.astype(np.uint8)


_REMOVABLE, _DEGREE = _neighbourhood_tables()


# --------------------------------------------------------------------------
# Result
@dataclasses.dataclass(frozen=True, eq=False)
class EdgeSegments:
    """Linked edge pixels of one image, grouped into ordered chains.

    Attributes
    ----------
    shape : (int, int)
        Image height H and width W.
    points : (N, 2) int32, pixels (x, y)
        All edge pixels, segment by segment; each segment's pixels are in
        order along its curve (consecutive pixels are 8-neighbours: within 1
        px in Chebyshev distance). Every pixel appears once.
    offsets : (S + 1,) int64
        Segment ``s`` owns ``points[offsets[s]:offsets[s + 1]]``;
        ``offsets[0] == 0``, ``offsets[-1] == N``, and every segment has at
        least one pixel.
    closed : (S,) bool
        The segment is a closed loop: its last pixel is an 8-neighbour of its
        first.

    Notes
    -----
    The arrays are made read-only; derive new segment sets with
    :meth:`select` and :meth:`masked`.
    """

    shape: tuple
    points: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray

    def __post_init__(self):
        shape = tuple(int(v) for v in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise HiatrackError(f"edge segments: shape must be (H, W) >= 1, got {self.shape}")
        points = np.ascontiguousarray(self.points, dtype=np.int32).reshape(-1, 2)
        offsets = np.ascontiguousarray(self.offsets, dtype=np.int64).reshape(-1)
        closed = np.ascontiguousarray(self.closed, dtype=bool).reshape(-1)
        if (offsets.size == 0 or offsets[0] != 0 or offsets[-1] != len(points)
                or np.any(np.diff(offsets) < 1)):
            raise HiatrackError("edge segments: offsets must rise strictly from 0 to the number "
                                f"of points ({len(points)})")
        if closed.size != offsets.size - 1:
            raise HiatrackError(f"edge segments: {closed.size} closed flags for "
                                f"{offsets.size - 1} segments")
        if len(points) and (points.min() < 0 or np.any(points.max(0) >= (shape[1], shape[0]))):
            raise HiatrackError(f"edge segments: a point lies outside the {shape[1]}x{shape[0]} "
                                "image")
        for name, arr in (("points", points), ("offsets", offsets), ("closed", closed)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "shape", shape)

    @classmethod
    def empty(cls, shape) -> EdgeSegments:
        """No segments in an image of ``shape`` (H, W)."""
        return cls(shape, np.zeros((0, 2), np.int32), np.zeros(1, np.int64), np.zeros(0, bool))

    @property
    def n_segments(self) -> int:
        """S, the number of segments."""
        return len(self.offsets) - 1

    @property
    def lengths(self) -> np.ndarray:
        """(S,) int64 pixels per segment."""
        return np.diff(self.offsets)

    @property
    def segment_index(self) -> np.ndarray:
        """(N,) int64 segment of each point."""
        return np.repeat(np.arange(self.n_segments), self.lengths)

    def segment(self, s: int) -> np.ndarray:
        """(N_s, 2) int32 pixels (x, y) of segment ``s``, in order along it."""
        if not -self.n_segments <= s < self.n_segments:
            raise HiatrackError(f"edge segments: segment {s} out of range "
                                f"0..{self.n_segments - 1}")
        s = s % self.n_segments
        return self.points[self.offsets[s]:self.offsets[s + 1]]

    def mask(self) -> np.ndarray:
        """(H, W) bool image of all the segments' pixels."""
        out = np.zeros(self.shape, bool)
        out[self.points[:, 1], self.points[:, 0]] = True
        return out

    def label_image(self) -> np.ndarray:
        """(H, W) int32 image: ``s + 1`` at the pixels of segment ``s``, 0 elsewhere."""
        out = np.zeros(self.shape, np.int32)
        out[self.points[:, 1], self.points[:, 0]] = self.segment_index + 1
        return out

    def select(self, keep) -> EdgeSegments:
        """The segments where ``keep`` is true.

        Parameters
        ----------
        keep : (S,) bool

        Returns
        -------
        EdgeSegments
            The kept segments, in their order, pixels unchanged.
        """
        keep = np.asarray(keep)
        if keep.dtype != bool or keep.shape != (self.n_segments,):
            raise HiatrackError(f"edge segments: select needs ({self.n_segments},) bool, got "
                                f"{keep.shape} {keep.dtype}")
        return self._take(np.flatnonzero(keep))

    def _take(self, which: np.ndarray) -> EdgeSegments:
        """Segments ``which`` (int array), in that order."""
        lengths = self.lengths[which]
        offsets = np.concatenate([[0], np.cumsum(lengths)])
        index = _ranges(self.offsets[which], lengths)
        return EdgeSegments(self.shape, self.points[index], offsets, self.closed[which])

    def masked(self, mask, *, min_length: int = 1) -> EdgeSegments:
        """Keep only the pixels inside ``mask``, splitting chains where they
        leave it.

        §3.5 masks the edge segments with the foreground region of background
        subtraction; a chain that leaves the mask and comes back becomes two
        segments (a closed loop that leaves it once becomes one open chain,
        starting where it comes back in).

        Parameters
        ----------
        mask : (H, W) bool
            Pixels to keep.
        min_length : int >= 1, keyword-only
            Pieces with fewer pixels are dropped.

        Returns
        -------
        EdgeSegments
            Pieces in the order of their segments, each in its segment's
            order; ``closed`` only for loops that lie wholly inside the mask.
        """
        mask = np.asarray(mask)
        if mask.dtype != bool or mask.shape != self.shape:
            raise HiatrackError(f"edge segments: the mask must be {self.shape} bool, got "
                                f"{mask.shape} {mask.dtype}")
        min_length = _check_min_length(min_length)
        if self.n_segments == 0:
            return self
        inside = mask[self.points[:, 1], self.points[:, 0]]
        seg = self.segment_index
        starts = self.offsets[:-1]
        lengths = self.lengths
        # Rotate every cut loop so that it starts at its first outside pixel:
        # then no run of inside pixels wraps around the loop's end.
        outside_pos = np.where(inside, len(inside), np.arange(len(inside)))
        first_out = np.minimum.reduceat(outside_pos, starts)
        cut = first_out < len(inside)
        shift = np.where(self.closed & cut, first_out - starts, 0)
        local = np.arange(len(inside)) - starts[seg]
        order = starts[seg] + (local + shift[seg]) % lengths[seg]
        inside = inside[order]
        # A run starts at an inside pixel that begins its segment or follows
        # an outside pixel.
        begins = inside & ((local == 0) | ~np.concatenate([[False], inside[:-1]]))
        run = np.cumsum(begins) - 1
        kept = np.flatnonzero(inside)
        run_of = run[kept]
        run_lengths = np.bincount(run_of, minlength=int(begins.sum()))
        closed = (self.closed & ~cut)[seg[order][begins]]
        long_enough = run_lengths >= min_length
        kept = kept[long_enough[run_of]]
        run_lengths = run_lengths[long_enough]
        offsets = np.concatenate([[0], np.cumsum(run_lengths)])
        return EdgeSegments(self.shape, self.points[order[kept]], offsets, closed[long_enough])


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(sum(lengths),) int64: ``starts[i] + arange(lengths[i])``, concatenated."""
    lengths = np.asarray(lengths, np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    out_starts = np.cumsum(lengths) - lengths
    return np.repeat(np.asarray(starts, np.int64) - out_starts, lengths) + np.arange(total)


def _check_min_length(min_length) -> int:
    if isinstance(min_length, bool) or not isinstance(min_length, (int, np.integer)) \
            or min_length < 1:
        raise HiatrackError(f"edge linking: min_length must be an integer >= 1, got {min_length!r}")
    return int(min_length)


# --------------------------------------------------------------------------
# Detection
def _check_image(image) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise HiatrackError(f"edge detection: the image must be uint8, got {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3))):
        raise HiatrackError(f"edge detection: the image must be (H, W) grey or (H, W, 3) BGR, "
                            f"got shape {image.shape}")
    if image.shape[0] < 3 or image.shape[1] < 3:
        raise HiatrackError(f"edge detection: the image is too small ({image.shape[1]}x"
                            f"{image.shape[0]})")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    return np.ascontiguousarray(image)


def _prepare(image, blur_sigma: float, colour: bool) -> np.ndarray:
    """The image Canny sees: grey (unless ``colour``), blurred by ``blur_sigma``."""
    import cv2

    if not np.isfinite(blur_sigma) or blur_sigma < 0:
        raise HiatrackError(f"edge detection: blur_sigma must be >= 0 px, got {blur_sigma}")
    image = _check_image(image)
    if image.ndim == 3 and not colour:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_sigma, borderType=cv2.BORDER_REPLICATE)
    return image


def gradient_magnitude(image, *, blur_sigma: float = 1.0, colour: bool = True) -> np.ndarray:
    """The gradient magnitude that :func:`detect_edges` thresholds.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8
        Grey or BGR image.
    blur_sigma : float >= 0, keyword-only
        Gaussian blur before differentiation, px.
    colour : bool, keyword-only
        For a BGR image, the largest of the three channels' magnitudes at
        each pixel (what ``cv2.Canny`` computes for a 3-channel image);
        otherwise the magnitude of the grey image.

    Returns
    -------
    (H, W) float32
        ``sqrt(dx² + dy²)`` of the 3 x 3 Sobel derivatives (unnormalized:
        a step of h grey levels gives 4 h, a ramp of g grey levels per px
        gives 8 g), the units of Canny's thresholds.
    """
    import cv2

    img = _prepare(image, blur_sigma, colour)
    magnitude = None
    for channel in cv2.split(img):  # channel by channel: 2-3 times faster than numpy
        dx = cv2.Sobel(channel, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
        dy = cv2.Sobel(channel, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
        m = cv2.magnitude(dx, dy)
        magnitude = m if magnitude is None else cv2.max(magnitude, m)
    return magnitude


def canny_thresholds(gray, *, blur_sigma: float = 1.0, colour: bool = True,
                     percentile: float = 90.0, low_ratio: float = 0.4,
                     min_high: float = 20.0) -> tuple[float, float]:
    """Canny hysteresis thresholds from the image's own gradients.

    ``high`` is the ``percentile``-th percentile of the gradient magnitude
    over all pixels (not less than ``min_high``), ``low = low_ratio * high``.

    Why this rule: edge pixels are a small fraction of an image (outlines
    one pixel wide; at 320 x 240 in the cluttered room of the synthetic
    recordings the strong outlines cover roughly 5-10 % of the pixels),
    while sensor noise, JPEG artefacts, shading and fine texture give most
    pixels a small, nonzero gradient. A high percentile of the distribution
    therefore sits above the gradient level of the bulk of the image —
    whatever its noise and texture — and below the contrast of object
    outlines, and it follows the image's contrast (exposure, a dim camera).
    The default 90 % is the rule of MATLAB's ``edge(..., 'canny')`` with 70 %
    moved up because the rooms are cluttered; the hysteresis ratio 0.4 is
    the same as MATLAB's, within Canny's recommended 2:1-3:1. On the bundled
    recordings (colour gradient, ``blur_sigma=1``) this gives high ≈ 85-135
    (a step of 20-35 grey levels) and low ≈ 35-55, whereas the person's
    outline has a magnitude above 80 on 95 % of its pixels. ``min_high`` keeps noise
    from being traced in an almost uniform image, where the percentile falls
    to the noise (or to 0).

    Parameters
    ----------
    gray : (H, W) or (H, W, 3) uint8
        The image (grey, or BGR when ``colour``).
    blur_sigma, colour : keyword-only
        As in :func:`gradient_magnitude`; pass what :func:`detect_edges`
        uses.
    percentile : float in (0, 100), keyword-only
    low_ratio : float in (0, 1], keyword-only
    min_high : float >= 0, keyword-only
        Sobel magnitude units (4 per grey level of a step).

    Returns
    -------
    low, high : float
        In the units of :func:`gradient_magnitude` (``cv2.Canny`` with
        ``L2gradient=True``).
    """
    if not 0 < percentile < 100:
        raise HiatrackError(f"canny thresholds: percentile must be in (0, 100), got {percentile}")
    if not 0 < low_ratio <= 1:
        raise HiatrackError(f"canny thresholds: low_ratio must be in (0, 1], got {low_ratio}")
    if not min_high >= 0:
        raise HiatrackError(f"canny thresholds: min_high must be >= 0, got {min_high}")
    magnitude = gradient_magnitude(gray, blur_sigma=blur_sigma, colour=colour).reshape(-1)
    k = min(int(round(percentile / 100.0 * (magnitude.size - 1))), magnitude.size - 1)
    high = max(float(np.partition(magnitude, k)[k]), float(min_high))
    return low_ratio * high, high


def detect_edges(image, *, low: float | None = None, high: float | None = None,
                 blur_sigma: float = 1.0, colour: bool = True, **threshold_options) -> np.ndarray:
    """Edge pixels of an image: Canny with the L2 gradient (§3.5).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8
        Grey or BGR image.
    low, high : float, optional, keyword-only
        Hysteresis thresholds in Sobel magnitude units (see
        :func:`gradient_magnitude`); both from :func:`canny_thresholds`
        when neither is given. ``low <= high``.
    blur_sigma : float >= 0, keyword-only
        Gaussian blur before Canny, px. 1 px suppresses the sensor noise and
        JPEG blocking of the bundled recordings (noise σ = 2 grey levels,
        0.7 px optical blur) and moves outlines by far less than a pixel.
    colour : bool, keyword-only
        For a BGR image, Canny on the three channels: at each pixel the
        channel with the largest gradient decides (OpenCV's multi-channel
        Canny). Body parts in clothes of contrasting colours (red sleeves, a
        blue shirt, yellow hands) against a grey room often differ in hue
        far more than in brightness; the grey image loses those outlines
        (on the bundled recordings the grey gradient is below 25 on 10 % of
        the person's outline pixels, the colour gradient below 80 on 5 %;
        93-94 % of the true contour pixels lie within 2 px of a colour edge,
        85-88 % of a grey one, which also gives more edge pixels: 5.6-6.4 k
        against 4.7-5.3 k per 320 x 240 frame). ``False`` runs Canny on the
        grey image.
    **threshold_options
        Passed on to :func:`canny_thresholds` (``percentile``,
        ``low_ratio``, ``min_high``).

    Returns
    -------
    (H, W) bool
        Edge pixels, about 1 px wide (Canny's non-maximum suppression).
    """
    import cv2

    prepared = _prepare(image, blur_sigma, colour)
    if low is None and high is None:
        low, high = canny_thresholds(prepared, blur_sigma=0.0, colour=colour,
                                     **threshold_options)
    elif low is None or high is None:
        raise HiatrackError("edge detection: give both low and high thresholds, or neither")
    elif threshold_options:
        raise HiatrackError("edge detection: threshold options need low=high=None")
    low, high = float(low), float(high)
    if not (np.isfinite(low) and np.isfinite(high) and 0 <= low <= high):
        raise HiatrackError(f"edge detection: need 0 <= low <= high, got low={low}, high={high}")
    edges = cv2.Canny(prepared, low, high, L2gradient=True)
    return edges > 0


# --------------------------------------------------------------------------
# Linking
def _neighbour_codes(flat_image: np.ndarray, index: np.ndarray, offsets: np.ndarray):
    """8-neighbourhood codes (bit k = neighbour k set) of padded flat pixels."""
    code = np.zeros(index.shape, np.intp)
    for k, off in enumerate(offsets):
        code |= flat_image[index + off].astype(np.intp) << k
    return code


def thin_edges(edges) -> np.ndarray:
    """Thin a binary edge image to 1-px-wide 8-connected curves.

    Simple points (deleting them changes no 8-connected component of the
    edges and no 4-connected component of the background) that are not
    ends are deleted until none is left; within one pass the pixels are
    visited in four parity classes ``(x mod 2, y mod 2)``, none of which
    holds two 8-neighbours, so that each class's deletions are independent
    and the topology is kept exactly. Canny's output loses only its
    "staircase" corners (a pixel whose two neighbours also touch each
    other), which would otherwise look like junctions.

    Parameters
    ----------
    edges : (H, W) bool

    Returns
    -------
    (H, W) bool
        A subset of ``edges`` with the same 8-connected components and holes.

    References
    ----------
    S. Yokoi, J. Toriwaki, T. Fukumura, "An analysis of topological
    properties of digitized binary pictures using local features", Computer
    Graphics and Image Processing 4(1), 1975 (the connectivity number).
    """
    edges = _check_edges(edges)
    padded, flat = _thin(edges)
    return padded[1:-1, 1:-1].astype(bool)


def _check_edges(edges) -> np.ndarray:
    edges = np.asarray(edges)
    if edges.dtype != bool or edges.ndim != 2 or min(edges.shape) < 1:
        raise HiatrackError(f"edge linking: edges must be an (H, W) bool image, got "
                            f"{edges.shape} {edges.dtype}")
    return edges


def _thin(edges: np.ndarray):
    """Thinning on a zero-padded copy: returns the padded uint8 image and the
    padded flat indices of its remaining pixels."""
    H, W = edges.shape
    padded = np.zeros((H + 2, W + 2), np.uint8)
    padded[1:-1, 1:-1] = edges
    flat_image = padded.reshape(-1)
    offsets = _NEIGHBOURS[:, 1] * (W + 2) + _NEIGHBOURS[:, 0]
    index = np.flatnonzero(flat_image)
    from hiatrack.compiled import load_kernels

    kern = load_kernels("hiatrack.imaging._kernels")
    if kern is not None:     # the same passes, compiled
        index = kern.thin_simple_points(flat_image, index, offsets.astype(np.int64),
                                        _REMOVABLE, W + 2)
        return padded, index
    while True:
        parity = (index % (W + 2)) % 2 + 2 * ((index // (W + 2)) % 2)
        removed = 0
        for c in range(4):
            candidates = index[parity == c]
            gone = candidates[_REMOVABLE[_neighbour_codes(flat_image, candidates, offsets)]]
            flat_image[gone] = 0
            removed += gone.size
        if removed == 0:
            return padded, index
        index = index[flat_image[index] != 0]


def link_edges(edges, *, min_length: int = 5) -> EdgeSegments:
    """Link edge pixels into ordered chains, broken at junctions (§3.5).

    Steps: thinning (:func:`thin_edges`); deletion of the junction pixels
    (more than two 8-neighbours), which leaves 8-connected pieces whose
    pixels have at most two neighbours each — simple paths or closed loops;
    ``cv2.findContours`` (``CHAIN_APPROX_NONE``) traces the outer border of
    each piece, which for such a piece walks an open path from wherever it
    starts to both ends and back (``2 n - 2`` steps), and a loop once
    (``n`` steps). Rotating the trace to start at an end and keeping ``n``
    pixels gives the chain. Pieces of fewer than ``min_length`` pixels are
    dropped.

    Parameters
    ----------
    edges : (H, W) bool
        Edge pixels, e.g. from :func:`detect_edges`.
    min_length : int >= 1, keyword-only
        Shortest kept piece, pixels.

    Returns
    -------
    EdgeSegments
        Every pixel of the thinned edges that is not a junction, in a piece
        of at least ``min_length`` pixels, exactly once. Open chains run
        from one end to the other; loops start at their first pixel in
        row-major order. Segments are in the order of ``cv2.findContours``.
    """
    import cv2

    edges = _check_edges(edges)
    min_length = _check_min_length(min_length)
    H, W = edges.shape
    padded, index = _thin(edges)
    flat_image = padded.reshape(-1)
    offsets = _NEIGHBOURS[:, 1] * (W + 2) + _NEIGHBOURS[:, 0]
    junction = _DEGREE[_neighbour_codes(flat_image, index, offsets)] > 2
    flat_image[index[junction]] = 0
    index = index[~junction]
    if index.size == 0:
        return EdgeSegments.empty((H, W))
    degree = np.zeros(flat_image.shape, np.uint8)
    degree[index] = _DEGREE[_neighbour_codes(flat_image, index, offsets)]

    traces, hierarchy = cv2.findContours(padded, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    outer = np.flatnonzero(hierarchy.reshape(-1, 4)[:, 3] < 0)
    traces = [traces[i] for i in outer]
    trace_lengths = np.array([len(t) for t in traces], np.int64)
    xy = np.concatenate(traces).reshape(-1, 2).astype(np.int64)  # padded coordinates
    trace_starts = np.cumsum(trace_lengths) - trace_lengths
    position = np.arange(len(xy))
    is_end = degree[xy[:, 1] * (W + 2) + xy[:, 0]] <= 1
    first_end = np.minimum.reduceat(np.where(is_end, position, len(xy)), trace_starts)
    closed = first_end == len(xy)
    rotation = np.where(closed, 0, first_end - trace_starts)
    n_pixels = np.where(closed, trace_lengths, trace_lengths // 2 + 1)

    keep = n_pixels >= min_length
    trace_starts, trace_lengths = trace_starts[keep], trace_lengths[keep]
    rotation, n_pixels, closed = rotation[keep], n_pixels[keep], closed[keep]
    which = np.repeat(np.arange(len(n_pixels)), n_pixels)
    step = _ranges(np.zeros(len(n_pixels), np.int64), n_pixels)
    take = trace_starts[which] + (rotation[which] + step) % trace_lengths[which]
    points = (xy[take] - 1).astype(np.int32)
    segment_offsets = np.concatenate([[0], np.cumsum(n_pixels)])
    return EdgeSegments((H, W), points, segment_offsets, closed)


# --------------------------------------------------------------------------
# Constant-curvature grouping
def _tangent_angles(segments: EdgeSegments, sigma: float):
    """Smoothed tangent angle and arc length along every chain.

    Beyond the ends of an open chain its points are continued by point
    reflection through the end point (which keeps a straight line straight);
    a loop wraps around.

    Returns
    -------
    theta : (N,) float64, radians
        Direction of the derivative-of-Gaussian (σ = ``sigma`` points) of
        the chain's coordinates, unwrapped along each segment.
    arc : (N,) float64, pixels
        Arc length from the segment's first point along the Gaussian-smoothed
        chain.
    """
    points = segments.points.astype(np.float64)
    starts, lengths = segments.offsets[:-1], segments.lengths
    seg = segments.segment_index
    radius = max(1, int(np.ceil(3 * sigma)))
    shifts = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 * (shifts / sigma) ** 2)
    weights /= weights.sum()
    slopes = weights * shifts / sigma**2          # derivative-of-Gaussian taps
    taps = np.stack([weights, slopes], axis=1)      # (K, 2)
    # (N, K) continued coordinates times the taps: smoothed and derivative, x and y
    cx, cy = _continued(points, segments, seg, radius, shifts)
    fx = cx @ taps
    fy = cy @ taps
    smooth = np.stack([fx[:, 0], fy[:, 0]], axis=1)
    deriv = np.stack([fx[:, 1], fy[:, 1]], axis=1)
    theta = np.arctan2(deriv[:, 1], deriv[:, 0])
    step = np.diff(theta, prepend=theta[:1])
    step = (step + np.pi) % (2 * np.pi) - np.pi
    step[starts] = 0.0
    theta = np.repeat(theta[starts], lengths) + _segment_cumsum(step, starts, lengths)
    ds = np.linalg.norm(np.diff(smooth, axis=0, prepend=smooth[:1]), axis=1)
    ds[starts] = 0.0
    return theta, _segment_cumsum(ds, starts, lengths)


def _continued(points, segments: EdgeSegments, seg, radius: int, shifts) -> tuple:
    """(N, K) x and y of every point's window of ``shifts``, continued past
    an open chain's ends by point reflection through the end point
    (``p(j) = a p[main] + b p[mirror]``) and wrapped around a loop; by the
    compiled kernel when numba loads (the same numbers)."""
    from hiatrack.compiled import load_kernels

    starts, lengths = segments.offsets[:-1], segments.lengths
    kern = load_kernels("hiatrack.imaging._kernels")
    if kern is not None:
        out = np.empty((2, len(points), len(shifts)))
        kern.continued_coordinates(np.ascontiguousarray(points, np.float64),
                                   np.asarray(starts, np.int64), np.asarray(lengths, np.int64),
                                   np.asarray(segments.closed, np.bool_), int(radius), out)
        return out[0], out[1]
    first = starts[seg][:, None]
    L = lengths[seg][:, None]
    j = (np.arange(len(points)) - starts[seg])[:, None] + shifts[None, :]   # (N, K)
    closed = segments.closed[seg][:, None]
    low, high = ~closed & (j < 0), ~closed & (j >= L)
    main = first + np.where(closed, j % L, np.clip(j, 0, L - 1))
    mirror = first + np.clip(np.where(low, -j, 2 * (L - 1) - j), 0, L - 1)
    a = np.where(low | high, 2.0, 1.0)
    b = np.where(low | high, -1.0, 0.0)
    return (a * points[main, 0] + b * points[mirror, 0],
            a * points[main, 1] + b * points[mirror, 1])


def _segment_cumsum(values: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Cumulative sum restarting at every segment (``values[starts]`` included)."""
    total = np.cumsum(values)
    before = total[starts] - values[starts]
    return total - np.repeat(before, lengths)


def _line_fit_residual(s: np.ndarray, theta: np.ndarray) -> float:
    """Largest |residual| of the least-squares line theta ~ s."""
    n = len(s)
    if n < 3:
        return 0.0
    s = s - s.sum() / n
    t = theta - theta.sum() / n
    sxx = float(s @ s)
    slope = float(s @ t) / sxx if sxx > 0 else 0.0
    return float(np.abs(t - slope * s).max())


def _segment_line_residuals(theta, arc, starts, lengths) -> np.ndarray:
    """(S,) :func:`_line_fit_residual` of every segment at once."""
    seg = np.repeat(np.arange(len(lengths)), lengths)
    n = lengths.astype(np.float64)
    s = arc - np.repeat(np.add.reduceat(arc, starts) / n, lengths)
    t = theta - np.repeat(np.add.reduceat(theta, starts) / n, lengths)
    sxx = np.add.reduceat(s * s, starts)
    sxt = np.add.reduceat(s * t, starts)
    slope = np.where(sxx > 0, sxt / np.where(sxx > 0, sxx, 1.0), 0.0)
    residual = np.maximum.reduceat(np.abs(t - slope[seg] * s), starts)
    return np.where(lengths < 3, 0.0, residual)


def _best_split(s: np.ndarray, theta: np.ndarray, k_min: int, k_max: int) -> int:
    """Index k in [k_min, k_max] (1 <= k_min <= k_max <= n - 1) minimizing the
    summed squared residuals of separate least-squares lines through [0, k)
    and [k, n)."""
    n = len(s)
    s = s - s.mean()
    t = theta - theta.mean()
    c = np.cumsum(np.stack([np.ones(n), s, t, s * s, s * t, t * t]), axis=1)
    k = np.arange(k_min, k_max + 1)
    left = c[:, k - 1]
    right = c[:, -1:] - left

    def sse(m):
        cnt, sx, st, sxx, sxt, stt = m
        vxx = sxx - sx * sx / cnt
        vxt = sxt - sx * st / cnt
        vtt = stt - st * st / cnt
        with np.errstate(invalid="ignore", divide="ignore"):
            return vtt - np.where(vxx > 1e-12, vxt * vxt / vxx, 0.0)

    return int(k[np.argmin(sse(left) + sse(right))])


def split_constant_curvature(segments: EdgeSegments, *, tolerance_deg: float = 15.0,
                             smoothing_px: float = 3.0, min_length: int = 5,
                             within=None) -> EdgeSegments:
    """Split chains into pieces of roughly constant curvature (§3.5).

    "[The image analysis component] groups the edges into constant
    curvature segments" (§3.5): along a straight line or a circular arc the
    tangent angle θ is a linear function of arc length s (slope = curvature,
    0 for a line, 1/r for an arc). θ(s) is computed from the chain smoothed
    by a Gaussian of σ = ``smoothing_px`` points (a derivative-of-Gaussian
    tangent; open chains are extended by point reflection through their
    ends, loops wrap around). A chain is accepted when one least-squares
    line θ ≈ a + b s explains it within ``tolerance_deg``; otherwise it is
    split where two separate least-squares lines fit best (prefix sums give
    every split point at once), and both parts are tested again. Next to a
    split the smoothed tangent mixes both sides, so the ``3 σ`` points
    nearest a cut are left out of the test. A loop that fails is first
    opened at its sharpest turn (largest |dθ/ds - mean curvature|).
    No split leaves a piece shorter than ``min_length`` (such a chain stays
    whole), so no pixel is lost to splitting; input chains shorter than
    ``min_length`` are dropped. Finally, neighbouring pieces whose union
    passes the test are merged again (the first split of a U, line - half
    circle - line, falls in the middle of the arc).

    The dissertation does not say how it groups; this is one way to do it,
    close to the recursive polygon splitting of Ramer and Douglas–Peucker
    applied to θ(s) instead of (x, y).

    Parameters
    ----------
    segments : EdgeSegments
        Ordered chains, e.g. from :func:`link_edges`.
    tolerance_deg : float > 0, keyword-only
        Largest deviation of the tangent angle from its straight-line fit,
        degrees. The pixel grid alone makes the smoothed tangent of a
        digital line or circle deviate from linear by up to about 6° (σ = 3;
        15° with σ = 1.5), a 90° corner by about 45°.
    smoothing_px : float > 0, keyword-only
        Gaussian σ along the chain, points.
    min_length : int >= 1, keyword-only
        Shortest piece a split may leave, and shortest kept chain, pixels.
    within : (H, W) bool, optional, keyword-only
        Only chains with a pixel in it are split; the others are kept whole
        (:func:`~hiatrack.imaging.analysis.analyze_view` passes the dilated
        foreground: the pieces of a chain wholly outside it would all be
        masked away). The chains that are split get the same pieces as
        without ``within`` (their tangent angles are computed over all
        chains, as without it).

    Returns
    -------
    EdgeSegments
        The pieces in chain order (each chain's pieces in its order), each
        with its chain's pixels in order; ``closed`` only for loops that were
        not split.

    References
    ----------
    U. Ramer, "An iterative procedure for the polygonal approximation of
    plane curves", Computer Graphics and Image Processing 1(3), 1972.
    """
    if not (np.isfinite(tolerance_deg) and tolerance_deg > 0):
        raise HiatrackError(f"constant-curvature split: tolerance_deg must be > 0, "
                            f"got {tolerance_deg}")
    if not (np.isfinite(smoothing_px) and smoothing_px > 0):
        raise HiatrackError(f"constant-curvature split: smoothing_px must be > 0, "
                            f"got {smoothing_px}")
    min_length = _check_min_length(min_length)
    if segments.n_segments == 0:
        return segments
    if within is not None:
        within = np.asarray(within)
        if within.dtype != bool or within.shape != segments.shape:
            raise HiatrackError(f"constant-curvature split: within must be {segments.shape} "
                                f"bool, got {within.shape} {within.dtype}")
    tolerance = np.deg2rad(tolerance_deg)
    margin = max(1, int(np.ceil(3 * smoothing_px)))
    theta, arc = _tangent_angles(segments, smoothing_px)
    starts, lengths = segments.offsets[:-1], segments.lengths
    points = segments.points.astype(np.float64)

    passes = _segment_line_residuals(theta, arc, starts, lengths) <= tolerance
    if within is not None:   # chains wholly outside are kept whole
        inside = within[segments.points[:, 1], segments.points[:, 0]]
        passes |= np.add.reduceat(inside.astype(np.int64), starts) == 0
    pieces = []   # (global point indices, closed) of every piece, in order
    for s_idx in range(segments.n_segments):
        a, n = int(starts[s_idx]), int(lengths[s_idx])
        index = np.arange(a, a + n)
        if passes[s_idx]:
            pieces.append((index, bool(segments.closed[s_idx])))
            continue
        th, sa = theta[index], arc[index]
        if not segments.closed[s_idx]:
            for lo, hi in _split_merge(th, sa, margin, tolerance, min_length, loop=False):
                pieces.append((index[lo:hi], False))
            continue
        # A loop: open it at its sharpest turn, then work on two turns of it
        # (a piece may run across the opening after merging).
        closing = float(np.linalg.norm(points[a] - points[a + n - 1]))
        ds = np.diff(sa, append=sa[-1] + closing)  # step from point i to i + 1
        dth = (np.roll(th, -1) - th + np.pi) % (2 * np.pi) - np.pi
        curvature = dth / np.maximum(ds, 1e-9)
        r = int(np.argmax(np.abs(curvature - curvature.mean())))
        index = np.roll(index, -r)
        dth, ds = np.roll(dth, -r), np.roll(ds, -r)
        th = th[r] + np.concatenate([[0.0], np.cumsum(np.tile(dth, 2)[:-1])])
        sa = np.concatenate([[0.0], np.cumsum(np.tile(ds, 2)[:-1])])
        for lo, hi in _split_merge(th, sa, margin, tolerance, min_length, loop=True):
            pieces.append((index[np.arange(lo, hi) % n], False))

    piece_lengths = np.array([len(p) for p, _ in pieces], np.int64)
    keep = piece_lengths >= min_length
    if not keep.any():
        return EdgeSegments.empty(segments.shape)
    take = np.concatenate([p for (p, _), k in zip(pieces, keep) if k])
    offsets = np.concatenate([[0], np.cumsum(piece_lengths[keep])])
    closed = np.array([c for _, c in pieces])[keep]
    return EdgeSegments(segments.shape, segments.points[take], offsets, closed)


def _split_merge(theta: np.ndarray, arc: np.ndarray, margin: int, tolerance: float,
                 min_length: int, *, loop: bool) -> list[tuple[int, int]]:
    """Pieces ``[lo, hi)`` of one chain whose θ(s) is linear within
    ``tolerance`` (radians): recursive splitting, then merging of
    neighbours whose union passes (a top-down split can cut an arc in two,
    e.g. in the middle of a U).

    For a loop of n points the arrays hold two turns (2 n points, the loop
    opened at point 0); pieces cover [0, n) and the last may be merged with
    the first, giving ``hi > n`` (indices modulo n).
    """
    n = len(theta) // 2 if loop else len(theta)

    def residual(lo, hi, cut_lo, cut_hi):
        inner_lo = lo + (margin if cut_lo else 0)
        inner_hi = hi - (margin if cut_hi else 0)
        if inner_hi - inner_lo < 2 * margin + 2:
            return 0.0  # too short to judge next to its cuts
        return _line_fit_residual(arc[inner_lo:inner_hi], theta[inner_lo:inner_hi])

    pieces = []
    stack = [(0, n, loop, loop)]
    while stack:
        lo, hi, cut_lo, cut_hi = stack.pop()
        if residual(lo, hi, cut_lo, cut_hi) <= tolerance:
            pieces.append([lo, hi, cut_lo, cut_hi])
            continue
        inner_lo = lo + (margin if cut_lo else 0)
        inner_hi = hi - (margin if cut_hi else 0)
        # neither part shorter than min_length, nor than the smoothing margin
        k_min = max(inner_lo + margin, lo + min_length)
        k_max = min(inner_hi - margin, hi - min_length)
        if k_min > k_max:
            pieces.append([lo, hi, cut_lo, cut_hi])
            continue
        k = inner_lo + _best_split(arc[inner_lo:inner_hi], theta[inner_lo:inner_hi],
                                   k_min - inner_lo, k_max - inner_lo)
        stack.append((k, hi, True, cut_hi))
        stack.append((lo, k, cut_lo, True))
    pieces.sort()
    while len(pieces) > 1:
        pairs = [(i, i + 1) for i in range(len(pieces) - 1)]
        if loop and len(pieces) > 2:
            pairs.append((len(pieces) - 1, 0))
        best, best_pair = np.inf, None
        for i, j in pairs:
            first, second = pieces[i], pieces[j]
            hi = second[1] + (n if j < i else 0)
            value = residual(first[0], hi, first[2], second[3])
            if value < best:
                best, best_pair = value, (i, j, hi)
        if best > tolerance:
            break
        i, j, hi = best_pair
        pieces[i] = [pieces[i][0], hi, pieces[i][2], pieces[j][3]]
        del pieces[j]
        if j < i:  # merged across a loop's opening: keep the list in order
            pieces.sort()
    return [(lo, hi) for lo, hi, _, _ in pieces]
