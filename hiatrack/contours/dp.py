"""Contour finding by dynamic programming (dissertation §4.4, eq. 4.13-4.14).

The energy of a contour is a sum of segment terms (eq. 4.13),

    E = Σ_j E_j(p_j, τ_j^+, τ_{j+1}^-, p_{j+1}),

where each ``E_j`` holds the segment's external energy, the prior on its two
tangents and (split off as unary terms) the prior on the control points.
Each control point ranges over ``N_P`` candidate positions on a small grid
whose first axis is perpendicular to ``p_{i+1} - p_{i-1}`` (§4.6), and each
tangent over ``N_T = N_l N_φ`` candidates of length ``l`` and direction
``φ`` around the current one. Because ``τ_j^+`` and ``τ_{j+1}^-`` appear in
segment ``j`` only, the minimization over them happens inside the stage:

    e_j(p_j, p_{j+1}) = min over (τ_j^+, τ_{j+1}^-) of E_j,

evaluated for all ``N_P² N_T²`` combinations at once with numpy (no Python
loop over candidates), and the recursion of eq. 4.14 runs over positions:

    s_0(p_0) = U_0(p_0),
    s_{j+1}(p_{j+1}) = min over p_j of (s_j(p_j) + e_j(p_j, p_{j+1})) + U_{j+1}(p_{j+1}).

Eq. 4.14 writes the value function over ``(τ_{i+1}^-, p_{i+1})``; since the
prior of eq. 4.11 is a sum over single dimensions, no term couples ``τ_i^-``
with ``τ_i^+``, so minimizing ``τ_{i+1}^-`` inside the stage (and keeping the
arg-min for the backtrack) gives the same optimum with smaller tables. That
is the ``O(N N_P² N_T²)`` of §4.4 for open contours. Closed contours:

* ``"exact"``: the recursion is repeated for every candidate of the first
  point (§4.4), vectorized as one extra array axis. The stage tables are
  shared by all repetitions, so the extra cost is ``O(N N_P³)`` on top of
  the ``O(N N_P² N_T²)`` of the tables, not a factor ``N_P`` on everything.
* ``"single-pass"``: the open solution from ``p_0`` to ``p_{N-1}``, then the
  closing segment's tangents optimized with its ends held there (§4.4). In
  the iterations of :func:`refine_contour` the point the pass starts from
  moves by one every pass, so no segment is always the neglected one.

Speed-ups of §4.4, both of which give up guaranteed optimality:

* pruning (:func:`prune_candidates`): keep, per control point, the ``k``
  candidate positions with the strongest (and best-aligned) gradient, unless
  the ratings hardly differ (standard deviation below a threshold);
* coarse to fine (:func:`optimize_contour`): an image pyramid, the contour
  found on a coarse level starting the next finer one with a narrower search
  range.

Within a level, passes repeat with the grid recentred on the last solution;
the current solution is always a candidate (grid centre, central length and
direction), so the energy never increases. When a pass no longer lowers
it, every range shrinks by ``shrink``, until the position step is below
``min_step_px``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.contours.energies import (
    EnergyConfig,
    EnergyImage,
    ShapePrior,
    external_energy_from_samples,
    measure_polarity,
    polarity_sign,
    position_cost,
    prepare_energy_image,
    sample_image,
    segment_sample_counts,
    tangent_cost,
)
from hiatrack.contours.hermite import (
    HermiteContour,
    hermite_weights,
    sample_parameters,
    tangent_length_direction,
)
from hiatrack.errors import HiatrackError

CLOSED_MODES = ("exact", "single-pass")
#: Largest number of curve samples one stage evaluates at once (memory bound).
_CHUNK_SAMPLES = 60_000


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """The discretization and schedule of the DP search (§4.4, §4.6).

    Attributes
    ----------
    grid : (int, int)
        Candidate positions per control point: odd counts along the normal
        axis (perpendicular to ``p_{i+1} - p_{i-1}``) and along it;
        ``N_P`` is their product (9 in §4.6).
    step_px : float
        Grid spacing at the start of a level, pixels of that level.
    n_lengths : int
        ``N_l``, odd (3 in §4.6).
    n_directions : int
        ``N_φ``, odd (9 in §4.6).
    length_range : float
        Tangent lengths span ``l exp(±length_range)`` at the start.
    direction_range_deg : float
        Tangent directions span ``φ ± direction_range_deg`` at the start.
    shrink : float
        Factor on every range when a pass no longer lowers the energy.
    min_step_px : float
        Stop when the grid spacing falls below this (finest level).
    max_passes : int
        Most DP passes per pyramid level.
    tolerance : float
        A pass "lowers the energy" when by more than ``tolerance`` (relative).
    closed_mode : {"exact", "single-pass"}
    prune_keep : int
        Keep this many candidate positions per point (0: no pruning; 4 is
        §4.6's "N_P = 4 after pruning").
    prune_min_std : float
        Keep all where the ratings' standard deviation is below this.
    levels : int
        Pyramid levels (1: the image only).
    """

    grid: tuple = (3, 3)
    step_px: float = 2.0
    n_lengths: int = 3
    n_directions: int = 9
    length_range: float = 0.3
    direction_range_deg: float = 20.0
    shrink: float = 0.5
    min_step_px: float = 0.25
    max_passes: int = 20
    tolerance: float = 1e-5
    closed_mode: str = "exact"
    prune_keep: int = 4
    prune_min_std: float = 0.02
    levels: int = 2

    def __post_init__(self):
        grid = tuple(int(g) for g in self.grid)
        if len(grid) != 2 or any(g < 1 or g % 2 == 0 for g in grid):
            raise HiatrackError(f"grid must be two odd counts, got {self.grid}")
        object.__setattr__(self, "grid", grid)
        for name in ("n_lengths", "n_directions"):
            value = getattr(self, name)
            if value < 1 or value % 2 == 0:
                raise HiatrackError(f"{name} must be odd and >= 1, got {value}")
        for name in ("step_px", "min_step_px"):
            if not getattr(self, name) > 0:
                raise HiatrackError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.length_range < 0 or self.direction_range_deg < 0:
            raise HiatrackError("length_range and direction_range_deg must be >= 0")
        if not 0 < self.shrink < 1:
            raise HiatrackError(f"shrink must be in (0, 1), got {self.shrink}")
        if self.max_passes < 1 or self.levels < 1:
            raise HiatrackError("max_passes and levels must be >= 1")
        if self.closed_mode not in CLOSED_MODES:
            raise HiatrackError(f"closed_mode must be one of {', '.join(CLOSED_MODES)}, got "
                                f"{self.closed_mode!r}")
        if self.prune_keep < 0:
            raise HiatrackError(f"prune_keep must be >= 0, got {self.prune_keep}")

    @property
    def n_positions(self) -> int:
        return self.grid[0] * self.grid[1]

    @property
    def n_tangents(self) -> int:
        return self.n_lengths * self.n_directions


@dataclasses.dataclass(frozen=True, eq=False)
class Candidates:
    """The discrete search space of one DP pass.

    Attributes
    ----------
    points : tuple of (P_i, 2) float64
        Candidate positions of each control point (``P_i`` may differ after
        pruning), pixels ``(x, y)``.
    tangents_in, tangents_out : (N, T, 2) float64
        Candidate ``τ_i^-`` and ``τ_i^+``.
    closed : bool
    centre : (N,) int
        Index of the current position among ``points[i]``.
    tangent_centre : int
        Index of the current tangent among the ``T``.
    """

    points: tuple
    tangents_in: np.ndarray
    tangents_out: np.ndarray
    closed: bool
    centre: np.ndarray
    tangent_centre: int = 0

    @property
    def n_points(self) -> int:
        return len(self.points)


@dataclasses.dataclass(frozen=True, eq=False)
class DPSolution:
    """The optimum over a candidate set.

    Attributes
    ----------
    contour : HermiteContour
    energy : float
        ``E`` of eq. 4.12 for it (what the DP minimized).
    position_index : (N,) int
        Chosen candidate position of each point.
    moved : bool
        Whether any position or tangent differs from the current one.
    """

    contour: HermiteContour
    energy: float
    position_index: np.ndarray
    moved: bool


@dataclasses.dataclass(frozen=True, eq=False)
class ContourFit:
    """Result of :func:`optimize_contour`.

    Attributes
    ----------
    contour : HermiteContour
        The contour found, full-resolution pixels.
    energy : float
        Its energy at the finest level.
    passes : int
        DP passes over all levels.
    converged : bool
        The search range shrank below ``min_step_px`` before ``max_passes``
        at every level (else it stopped at the limit: a status, not an error).
    sign : int
        The polarity used (+1, -1, 0).
    energies : tuple of float
        Energy after each pass (per level, not comparable across levels).
    """

    contour: HermiteContour
    energy: float
    passes: int
    converged: bool
    sign: int
    energies: tuple = ()


# --------------------------------------------------------------------------
# Candidates
# --------------------------------------------------------------------------
def grid_axes(contour: HermiteContour) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes of each control point's position grid (§4.6).

    Returns
    -------
    normal : (N, 2) float64
        Perpendicular to ``p_{i+1} - p_{i-1}`` (``p_{i+1} - p_i`` or
        ``p_i - p_{i-1}`` at the ends of an open contour), turned like the
        curve normals: ``(-u_y, u_x)``.
    along : (N, 2) float64
        Along ``p_{i+1} - p_{i-1}``.
    """
    p = contour.points
    nxt, prv = np.roll(p, -1, axis=0), np.roll(p, 1, axis=0)
    if not contour.closed:
        nxt[-1], prv[0] = p[-1], p[0]
    u = nxt - prv
    # fall back to the tangents where neighbours coincide
    tiny = np.linalg.norm(u, axis=1) < 1e-9
    u[tiny] = (contour.tangents_in + contour.tangents_out)[tiny]
    norm = np.linalg.norm(u, axis=1, keepdims=True)
    u = np.divide(u, norm, out=np.tile([1.0, 0.0], (len(p), 1)), where=norm > 1e-12)
    return np.stack([-u[:, 1], u[:, 0]], axis=1), u


def _centred(count: int) -> np.ndarray:
    return np.arange(count) - (count - 1) / 2.0


def build_candidates(contour: HermiteContour, config: SearchConfig, *, step_px: float,
                     length_range: float, direction_range_rad: float) -> Candidates:
    """Candidate positions and tangents around a contour (§4.6).

    Parameters
    ----------
    contour : HermiteContour
        The current estimate: grid centres and central tangents.
    config : SearchConfig
        Counts (grid, ``N_l``, ``N_φ``).
    step_px : float
        Grid spacing, pixels.
    length_range : float
        Lengths ``l exp(s)`` for ``s`` evenly in ``[-length_range, length_range]``.
    direction_range_rad : float
        Directions ``φ + a`` for ``a`` evenly in ``[-range, range]``.

    Returns
    -------
    Candidates
    """
    normal, along = grid_axes(contour)
    a, b = np.meshgrid(_centred(config.grid[0]), _centred(config.grid[1]), indexing="ij")
    offsets = step_px * (a.ravel()[None, :, None] * normal[:, None, :]
                         + b.ravel()[None, :, None] * along[:, None, :])  # (N, P, 2)
    positions = contour.points[:, None, :] + offsets
    centre = (config.grid[0] // 2) * config.grid[1] + config.grid[1] // 2

    log_scale = np.linspace(-length_range, length_range, config.n_lengths) \
        if config.n_lengths > 1 else np.zeros(1)
    turn = np.linspace(-direction_range_rad, direction_range_rad, config.n_directions) \
        if config.n_directions > 1 else np.zeros(1)
    ls, tn = np.meshgrid(np.exp(log_scale), turn, indexing="ij")
    ls, tn = ls.ravel(), tn.ravel()
    t_centre = (config.n_lengths // 2) * config.n_directions + config.n_directions // 2

    def tangent_set(tangents):
        length, direction = tangent_length_direction(tangents)
        length = np.maximum(length, 1e-3)
        lengths = length[:, None] * ls[None, :]
        directions = direction[:, None] + tn[None, :]
        out = np.stack([lengths * np.cos(directions), lengths * np.sin(directions)], axis=-1)
        out[:, t_centre] = tangents  # exactly the current tangent
        return out

    return Candidates(tuple(positions[i] for i in range(contour.n_points)),
                      tangent_set(contour.tangents_in), tangent_set(contour.tangents_out),
                      contour.closed, np.full(contour.n_points, centre), t_centre)


def prune_candidates(candidates: Candidates, contour: HermiteContour,
                     energy_image: EnergyImage, config: EnergyConfig, sign: int, *,
                     keep: int, min_std: float) -> Candidates:
    """Drop improbable candidate positions before the DP (§4.4).

    Each candidate of point ``i`` is rated by the gradient strength there
    (magnitude kind) or by the gradient's component along the grid normal,
    clamped by the polarity (the expected gradient direction, explicit in
    the Hermite representation). The ``keep`` best stay, and always the
    current position; where the ratings' standard deviation is below
    ``min_std`` all stay ("it is more robust to consider all").

    Returns
    -------
    Candidates
        With fewer positions per point (``centre`` re-indexed).
    """
    if keep <= 0:
        return candidates
    normal, _ = grid_axes(contour)
    points, centres = [], []
    for i, pts in enumerate(candidates.points):
        c = int(candidates.centre[i])
        if len(pts) <= keep:
            points.append(pts)
            centres.append(c)
            continue
        if config.kind == "magnitude":
            rating = sample_image(energy_image.magnitude, pts[:, 0], pts[:, 1])
        else:
            g = sample_image(energy_image.gradient, pts[:, 0], pts[:, 1])
            along = g @ normal[i].astype(np.float32)
            rating = np.abs(along) if sign == 0 else np.maximum(sign * along, 0.0)
        if float(np.std(rating)) < min_std:
            points.append(pts)
            centres.append(c)
            continue
        rating = rating.astype(np.float64)
        rating[c] = np.inf  # the current position always stays
        chosen = np.sort(np.argsort(-rating, kind="stable")[:keep])
        points.append(pts[chosen])
        centres.append(int(np.flatnonzero(chosen == c)[0]))
    return dataclasses.replace(candidates, points=tuple(points), centre=np.array(centres))


# --------------------------------------------------------------------------
# Stage tables
# --------------------------------------------------------------------------
def stage_table(energy_image: EnergyImage, config: EnergyConfig, sign: int,
                start_points, tangents_out, tangents_in, end_points, samples: int,
                cost_out, cost_in) -> tuple[np.ndarray, np.ndarray]:
    """``e_j(p_j, p_{j+1})`` and its best tangent pair for one segment.

    Evaluates the segment cubic of eq. 4.3 for every combination of the
    candidates at once: ``(P_a, T, T, P_b, K)`` samples.

    Parameters
    ----------
    energy_image : EnergyImage
    config : EnergyConfig
    sign : int
    start_points : (P_a, 2)
        Candidates of ``p_j``.
    tangents_out : (T_a, 2)
        Candidates of ``τ_j^+``.
    tangents_in : (T_b, 2)
        Candidates of ``τ_{j+1}^-``.
    end_points : (P_b, 2)
        Candidates of ``p_{j+1}``.
    samples : int
        K, samples along the segment.
    cost_out : (T_a,) float
        Prior cost of each ``τ_j^+``.
    cost_in : (T_b,) float
        Prior cost of each ``τ_{j+1}^-``.

    Returns
    -------
    cost : (P_a, P_b) float64
        ``min over tangents of (w E_ext + cost_out + cost_in)``.
    best : (P_a, P_b) int64
        Flat index ``t_a * T_b + t_b`` of the minimizing tangent pair.
    """
    pa = np.asarray(start_points, np.float32)
    pb = np.asarray(end_points, np.float32)
    ta = np.asarray(tangents_out, np.float32)
    tb = np.asarray(tangents_in, np.float32)
    Pa, Pb, Ta, Tb = len(pa), len(pb), len(ta), len(tb)
    t = sample_parameters(samples)
    w0 = hermite_weights(t).astype(np.float32)  # (K, 4)
    w1 = hermite_weights(t, 1).astype(np.float32)
    prior = (np.asarray(cost_out, np.float64)[:, None]
             + np.asarray(cost_in, np.float64)[None, :]).ravel()  # (Ta*Tb,)
    # the segment's samples depend on (p_a, p_b) and on (τ_a, τ_b) through two small
    # tables each: Q = (w_0 p_a + w_1 p_b) + (w_2 τ_a + w_3 τ_b), likewise Q'
    ends = [np.outer(pa[:, d], w[:, 0])[:, None, :] + np.outer(pb[:, d], w[:, 1])[None, :, :]
            for w in (w0, w1) for d in (0, 1)]  # (Pa, Pb, K) each
    tans = [np.outer(ta[:, d], w[:, 2])[:, None, :] + np.outer(tb[:, d], w[:, 3])[None, :, :]
            for w in (w0, w1) for d in (0, 1)]  # (Ta, Tb, K) each
    external = np.empty((Pa * Ta, Tb, Pb), np.float32)
    # blocks of (p_a, τ_a) pairs keep the working set small (cache, memory)
    pairs = max(1, _CHUNK_SAMPLES // max(1, Tb * Pb * samples))
    ia_all, it_all = np.divmod(np.arange(Pa * Ta), Ta)
    for lo in range(0, Pa * Ta, pairs):
        ia, it = ia_all[lo:lo + pairs], it_all[lo:lo + pairs]
        coords = [e[ia][:, None, :, :] + t[it][:, :, None, :] for e, t in zip(ends, tans)]
        external[lo:lo + pairs] = external_energy_from_samples(energy_image, config, sign,
                                                               *coords)  # (c, Tb, Pb)
    total = (config.external_weight * external.astype(np.float64)).reshape(Pa, Ta, Tb, Pb) \
        .transpose(0, 3, 1, 2).reshape(Pa, Pb, Ta * Tb) + prior
    best = np.argmin(total, axis=2)
    cost = np.take_along_axis(total, best[:, :, None], 2)[..., 0]
    return cost, best


# --------------------------------------------------------------------------
# The recursions (eq. 4.14)
# --------------------------------------------------------------------------
def solve_open(unary: list, tables: list) -> tuple[float, np.ndarray]:
    """Minimize ``Σ_i U_i(p_i) + Σ_j e_j(p_j, p_{j+1})`` over a chain.

    Parameters
    ----------
    unary : list of N arrays (P_i,)
    tables : list of N - 1 arrays (P_j, P_{j+1})

    Returns
    -------
    energy : float
    choice : (N,) int64
    """
    s = np.asarray(unary[0], np.float64)
    back = []
    for j, table in enumerate(tables):
        total = s[:, None] + table
        arg = np.argmin(total, axis=0)
        back.append(arg)
        s = total[arg, np.arange(table.shape[1])] + unary[j + 1]
    choice = np.empty(len(unary), np.int64)
    choice[-1] = int(np.argmin(s))
    energy = float(s[choice[-1]])
    for j in range(len(tables) - 1, -1, -1):
        choice[j] = back[j][choice[j + 1]]
    return energy, choice


def solve_closed(unary: list, tables: list) -> tuple[float, np.ndarray]:
    """Exact minimum over a closed chain: the open recursion repeated for
    every candidate of ``p_0`` (§4.4), all repetitions at once.

    Parameters
    ----------
    unary : list of N arrays (P_i,)
    tables : list of N arrays; ``tables[j]`` is (P_j, P_{(j+1) mod N})

    Returns
    -------
    energy : float
    choice : (N,) int64
    """
    P0 = len(unary[0])
    s = np.full((P0, P0), np.inf)
    s[np.arange(P0), np.arange(P0)] = unary[0]  # s[start, current]
    back = []
    for j, table in enumerate(tables[:-1]):
        total = s[:, :, None] + table[None, :, :]  # (start, p_j, p_{j+1})
        arg = np.argmin(total, axis=1)
        back.append(arg)
        s = np.take_along_axis(total, arg[:, None, :], 1)[:, 0, :] + unary[j + 1]
    closing = s + tables[-1].T  # (start, p_{N-1}) + e_{N-1}(p_{N-1}, start)
    last = np.argmin(closing, axis=1)
    totals = closing[np.arange(P0), last]
    start = int(np.argmin(totals))
    choice = np.empty(len(unary), np.int64)
    choice[0], choice[-1] = start, last[start]
    for j in range(len(tables) - 2, 0, -1):
        choice[j] = back[j][start, choice[j + 1]]
    return float(totals[start]), choice


def solve_closed_single_pass(unary: list, tables: list) -> tuple[float, np.ndarray]:
    """The single-pass approximation for closed chains (§4.4): the open
    optimum from ``p_0`` to ``p_{N-1}``, plus the closing segment at those
    ends (its tangents are still optimized, inside ``tables[-1]``)."""
    energy, choice = solve_open(unary, tables[:-1])
    return energy + float(tables[-1][choice[-1], choice[0]]), choice


# --------------------------------------------------------------------------
# One pass
# --------------------------------------------------------------------------
def dp_pass(candidates: Candidates, expected: HermiteContour, energy_image: EnergyImage,
            config: EnergyConfig, prior: ShapePrior, sign: int, sample_counts, *,
            closed_mode: str = "exact", start: int = 0) -> DPSolution:
    """One DP over a candidate set.

    Parameters
    ----------
    candidates : Candidates
    expected : HermiteContour
        ``H̄`` of the prior.
    energy_image : EnergyImage
    config : EnergyConfig
    prior : ShapePrior
    sign : int
        Resolved polarity.
    sample_counts : (S,) int
        Samples per segment.
    closed_mode : {"exact", "single-pass"}
    start : int
        For ``"single-pass"``: the point the open pass starts at.

    Returns
    -------
    DPSolution
    """
    N = candidates.n_points
    closed = candidates.closed
    if expected.n_points != N or expected.closed != closed:
        raise HiatrackError("the expected contour must match the candidates (points, closed)")
    s_pos, s_len, s_dir = prior.sigmas(N)
    unary = [position_cost(candidates.points[i], expected.points[i], s_pos[i])
             for i in range(N)]
    c_out = tangent_cost(candidates.tangents_out, expected.tangents_out[:, None],
                         s_len[:, None], s_dir[:, None])  # (N, T)
    c_in = tangent_cost(candidates.tangents_in, expected.tangents_in[:, None],
                        s_len[:, None], s_dir[:, None])
    n_seg = N if closed else N - 1
    tables, bests = [], []
    for j in range(n_seg):
        b = (j + 1) % N
        cost, best = stage_table(energy_image, config, sign, candidates.points[j],
                                 candidates.tangents_out[j], candidates.tangents_in[b],
                                 candidates.points[b], int(sample_counts[j]), c_out[j], c_in[b])
        tables.append(cost)
        bests.append(best)

    if not closed:
        energy, choice = solve_open(unary, tables)
    elif closed_mode == "exact":
        energy, choice = solve_closed(unary, tables)
    else:
        order = (np.arange(N) + start) % N  # rotate so that the pass starts at `start`
        energy, rotated = solve_closed_single_pass([unary[i] for i in order],
                                                   [tables[i] for i in order])
        choice = np.empty(N, np.int64)
        choice[order] = rotated

    T = candidates.tangents_in.shape[1]
    points = np.array([candidates.points[i][choice[i]] for i in range(N)])
    t_in = expected.tangents_in.copy()
    t_out = expected.tangents_out.copy()
    # unused end tangents of an open contour keep the current value
    t_in[0] = candidates.tangents_in[0, candidates.tangent_centre]
    t_out[-1] = candidates.tangents_out[-1, candidates.tangent_centre]
    moved = bool(np.any(choice != candidates.centre))
    for j in range(n_seg):
        b = (j + 1) % N
        flat = bests[j][choice[j], choice[b]]
        ta, tb = divmod(int(flat), T)
        t_out[j] = candidates.tangents_out[j, ta]
        t_in[b] = candidates.tangents_in[b, tb]
        moved |= ta != candidates.tangent_centre or tb != candidates.tangent_centre
    return DPSolution(HermiteContour(points, t_in, t_out, closed), energy, choice, moved)


# --------------------------------------------------------------------------
# Iterations and the pyramid
# --------------------------------------------------------------------------
def refine_contour(contour: HermiteContour, expected: HermiteContour,
                   energy_image: EnergyImage, energy: EnergyConfig, prior: ShapePrior,
                   search: SearchConfig, sign: int, *, start_scale: float = 1.0,
                   min_step_px: float | None = None) -> tuple:
    """DP passes on one image (level) until the search range has shrunk.

    Parameters
    ----------
    contour : HermiteContour
        Start.
    expected : HermiteContour
        ``H̄``.
    energy_image, energy, prior, search, sign
        As in :func:`dp_pass`; ``search`` gives the ranges and schedule.
    start_scale : float
        Initial ranges are ``start_scale`` times the configured ones.
    min_step_px : float, optional
        Stop below this grid spacing (default ``search.min_step_px``).

    Returns
    -------
    contour : HermiteContour
    energy : float
    passes : int
    converged : bool
    energies : list of float
    """
    min_step = search.min_step_px if min_step_px is None else min_step_px
    counts = segment_sample_counts(contour, energy)
    scale = float(start_scale)
    current, current_energy = contour, np.inf
    energies: list = []
    converged = False
    passes = 0
    while passes < search.max_passes:
        step = search.step_px * scale
        if step < min_step:
            converged = True
            break
        cands = build_candidates(current, search, step_px=step,
                                 length_range=search.length_range * scale,
                                 direction_range_rad=np.radians(search.direction_range_deg)
                                 * scale)
        cands = prune_candidates(cands, current, energy_image, energy, sign,
                                 keep=search.prune_keep, min_std=search.prune_min_std)
        sol = dp_pass(cands, expected, energy_image, energy, prior, sign, counts,
                      closed_mode=search.closed_mode, start=passes % current.n_points)
        passes += 1
        improved = sol.energy < current_energy - search.tolerance * max(1.0,
                                                                        abs(current_energy))
        if sol.energy <= current_energy:
            current, current_energy = sol.contour, sol.energy
        energies.append(current_energy)
        if not improved or not sol.moved:
            scale *= search.shrink
    else:
        converged = search.step_px * scale < min_step
    return current, float(current_energy), passes, converged, energies


def energy_pyramid(image: np.ndarray, levels: int, config: EnergyConfig) -> list:
    """Energy images of an image pyramid (``cv2.pyrDown``), finest first.
    Level ``l`` has coordinates ``x / 2^l`` (pyrDown keeps the even pixels)."""
    import cv2

    from hiatrack.contours.energies import as_grey_float

    grey = as_grey_float(image)
    out = [prepare_energy_image(grey, config)]
    for _ in range(1, levels):
        if min(grey.shape) < 16:
            break
        grey = cv2.pyrDown(grey)
        out.append(prepare_energy_image(grey, config))
    return out


def resolve_sign(polarity: str, contour: HermiteContour, energy_image: EnergyImage) -> int:
    """The polarity sign: measured on the contour for ``"auto"``."""
    if polarity == "auto":
        return measure_polarity(contour, energy_image)
    return polarity_sign(polarity)


def optimize_contour(image: np.ndarray, initial: HermiteContour,
                     expected: HermiteContour | None = None, *,
                     energy: EnergyConfig | None = None, prior: ShapePrior | None = None,
                     search: SearchConfig | None = None, sign: int | None = None,
                     pyramid: list | None = None, start_scale: float = 1.0) -> ContourFit:
    """Find the contour near ``initial`` that minimizes eq. 4.12 (§4.4).

    Coarse to fine over ``search.levels`` pyramid levels; on each, DP passes
    (:func:`refine_contour`). Finer levels start with half the configured
    ranges, around the solution of the coarser level (§4.4).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
        Grey or BGR.
    initial : HermiteContour
        Starting contour, pixels of ``image``.
    expected : HermiteContour, optional
        ``H̄`` of the prior (default: ``initial``).
    energy, prior, search : EnergyConfig, ShapePrior, SearchConfig, optional
        Defaults: the classes' defaults.
    sign : int, optional
        Polarity sign; default from ``energy.polarity`` (measured on
        ``initial`` for ``"auto"``).
    pyramid : list of EnergyImage, optional
        Precomputed :func:`energy_pyramid` of ``image`` (finest first).
    start_scale : float
        Factor on the configured ranges at the coarsest level (finer levels
        start at half of it).

    Returns
    -------
    ContourFit
    """
    energy = EnergyConfig() if energy is None else energy
    prior = ShapePrior() if prior is None else prior
    search = SearchConfig() if search is None else search
    expected = initial if expected is None else expected
    if pyramid is None:
        pyramid = energy_pyramid(image, search.levels, energy)
    pyramid = pyramid[:search.levels]
    if sign is None:
        sign = resolve_sign(energy.polarity, initial, pyramid[0])
    current = initial
    total_passes, all_converged, energies = 0, True, []
    value = np.inf
    for level in range(len(pyramid) - 1, -1, -1):
        factor = 0.5 ** level
        coarsest = level == len(pyramid) - 1
        contour, value, passes, converged, history = refine_contour(
            current.scaled(factor), expected.scaled(factor), pyramid[level], energy,
            prior.scaled(factor), search, sign,
            start_scale=start_scale if coarsest else 0.5 * start_scale,
            min_step_px=search.min_step_px if level == 0 else max(search.min_step_px, 0.5))
        current = contour.scaled(1.0 / factor)
        total_passes += passes
        all_converged &= converged
        energies.extend(history)
    return ContourFit(current, float(value), total_passes, bool(all_converged), int(sign),
                      tuple(energies))
