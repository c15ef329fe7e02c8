"""Several camera views tiled into one image (four views: 2 × 2), each
labelled with its camera's name, for overlay videos and figures.

Pure: arrays in, a BGR ``uint8`` array out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hiatrack.errors import HiatrackError


def grid_shape(count: int, columns: int | None = None) -> tuple[int, int]:
    """``(rows, columns)`` of the grid for ``count`` tiles: ``ceil(sqrt(n))``
    columns unless given (1 → 1 × 1, 2 → 1 × 2, 3 and 4 → 2 × 2, 5 and 6 →
    2 × 3, 9 → 3 × 3)."""
    if count < 1:
        raise HiatrackError("mosaic: no views to tile")
    cols = int(columns) if columns is not None else math.ceil(math.sqrt(count))
    if cols < 1:
        raise HiatrackError(f"mosaic: columns must be >= 1, got {columns}")
    cols = min(cols, count)
    return math.ceil(count / cols), cols


def mosaic(images: Sequence[np.ndarray], names: Sequence[str] | None = None, *,
           columns: int | None = None, scale: float = 1.0, gap: int = 2,
           background=(0, 0, 0), font_scale: float = 0.5) -> np.ndarray:
    """Tile views into a grid, row by row.

    Parameters
    ----------
    images : sequence of (H_i, W_i) or (H_i, W_i, 3|4) uint8
        Grey or BGR(A) views, e.g. one per camera in rig order.
    names : sequence of str, optional
        A label per view (camera names), written in the top-left corner of
        its tile.
    columns : int, optional
        Grid width; default ``ceil(sqrt(len(images)))`` (:func:`grid_shape`).
    scale : float
        Every view is resized by this factor first (``cv2.INTER_AREA`` when
        shrinking), e.g. 0.5 to halve a 4 × 640 × 480 mosaic to 640 × 480.
    gap : int
        Pixels between tiles (and none around the edge).
    background : (3,) int, BGR
        Colour of the gaps and of cells without a view, or around a view
        smaller than the largest.
    font_scale : float
        Label size (``cv2.FONT_HERSHEY_SIMPLEX``).

    Returns
    -------
    mosaic : (rows × h + (rows - 1) gap, cols × w + (cols - 1) gap, 3) uint8
        BGR; ``(w, h)`` is the largest view after scaling, each view sits in
        the top-left of its cell.
    """
    import cv2

    from hiatrack.render.overlay import put_text, to_bgr

    images = list(images)
    if names is not None and len(names) != len(images):
        raise HiatrackError(f"mosaic: {len(images)} views but {len(names)} names")
    if not scale > 0:
        raise HiatrackError(f"mosaic: scale must be > 0, got {scale}")
    rows, cols = grid_shape(len(images), columns)
    tiles = []
    for img in images:
        bgr = to_bgr(img)
        if scale != 1.0:
            h, w = bgr.shape[:2]
            size = (max(1, round(w * scale)), max(1, round(h * scale)))
            interp = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
            bgr = cv2.resize(bgr, size, interpolation=interp)
        tiles.append(bgr)
    tile_h = max(t.shape[0] for t in tiles)
    tile_w = max(t.shape[1] for t in tiles)
    gap = max(0, int(gap))
    out = np.empty((rows * tile_h + (rows - 1) * gap, cols * tile_w + (cols - 1) * gap, 3),
                   np.uint8)
    out[:] = np.asarray(background, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        y, x = r * (tile_h + gap), c * (tile_w + gap)
        if names is not None and names[i]:
            (_, th), _ = cv2.getTextSize(str(names[i]), cv2.FONT_HERSHEY_SIMPLEX,
                                         font_scale, 1)
            tile = put_text(tile, str(names[i]), (4, 4 + th), scale=font_scale)
        out[y:y + tile.shape[0], x:x + tile.shape[1]] = tile
    return out
