"""Synthetic feature streams with known occurrences, for tests and experiments.

A background stream moves smoothly between random key poses (uniform in the
normalized range, i.e. within the joint limits); a template is replayed at
another speed (linear resampling in time), blended into the stream at a known
frame, and noise is added. The recognizer should find the occurrence with
its true start, and nothing else.
"""

from __future__ import annotations

import numpy as np


def smooth_random(rng: np.random.Generator, n_frames: int, n_features: int, *,
                  key_every: int = 12, low: float = 0.05, high: float = 0.95) -> np.ndarray:
    """A smooth random stream: uniform random keys every ``key_every``
    frames, monotone cubic (PCHIP) in between.

    Returns
    -------
    stream : (n_frames, n_features) float64, within [low, high]
    """
    from hiatrack.synth.motion import interpolate_pchip

    key_frames = np.arange(0, n_frames + key_every, key_every, dtype=np.float64)
    keys = rng.uniform(low, high, (len(key_frames), n_features))
    return interpolate_pchip(key_frames, keys, np.arange(n_frames, dtype=np.float64))


def replay(template: np.ndarray, speed: float) -> np.ndarray:
    """The template played ``speed`` times as fast (linear interpolation).

    Parameters
    ----------
    template : (M, k) float64
    speed : float > 0

    Returns
    -------
    (L, k) float64 with ``L = round((M - 1) / speed) + 1``; the first and last
    rows equal the template's.
    """
    template = np.asarray(template, dtype=np.float64)
    M = template.shape[0]
    L = int(round((M - 1) / speed)) + 1
    pos = np.linspace(0.0, M - 1, L)
    return np.stack([np.interp(pos, np.arange(M), template[:, c])
                     for c in range(template.shape[1])], axis=1)


def embed(stream: np.ndarray, segment: np.ndarray, at: int, *, blend: int = 6) -> np.ndarray:
    """``segment`` written into ``stream`` from row ``at`` on, with the
    ``blend`` rows before and after faded from the stream to the segment's
    first and last rows, so that the motion stays continuous.

    Returns
    -------
    (T, k) float64, a copy
    """
    out = np.array(stream, dtype=np.float64)
    L = len(segment)
    out[at:at + L] = segment
    for b in range(1, blend + 1):
        w = b / (blend + 1)      # weight of the background
        if at - b >= 0:
            out[at - b] = w * stream[at - b] + (1 - w) * segment[0]
        if at + L - 1 + b < len(out):
            out[at + L - 1 + b] = w * stream[at + L - 1 + b] + (1 - w) * segment[-1]
    return out


def stream_with_occurrences(rng: np.random.Generator, template: np.ndarray, n_frames: int,
                            speeds, *, noise: float = 0.02, key_every: int = 12,
                            gap: int | None = None):
    """A background stream holding one replay of the template per speed.

    Parameters
    ----------
    rng : numpy.random.Generator
    template : (M, k) float64
    n_frames : int
    speeds : sequence of float
    noise : float
        Standard deviation of the Gaussian noise added everywhere.
    gap : int, optional
        Least background frames between occurrences (default 2M).

    Returns
    -------
    stream : (n_frames, k) float64
    starts : (P,) int64
        Row where each replay begins, in the order of ``speeds``.
    lengths : (P,) int64
    """
    template = np.asarray(template, dtype=np.float64)
    M, k = template.shape
    gap = 2 * M if gap is None else int(gap)
    segments = [replay(template, v) for v in speeds]
    need = sum(len(s) for s in segments) + gap * (len(segments) + 1)
    if need > n_frames:
        raise ValueError(f"{n_frames} frames cannot hold the replays ({need} needed)")
    slack = n_frames - need
    cuts = np.sort(rng.integers(0, slack + 1, len(segments)))
    stream = smooth_random(rng, n_frames, k, key_every=key_every)
    starts = []
    for i, seg in enumerate(segments):
        at = gap * (i + 1) + int(cuts[i]) + sum(len(s) for s in segments[:i])
        stream = embed(stream, seg, at)
        starts.append(at)
    stream = stream + rng.normal(0.0, noise, stream.shape)
    return stream, np.array(starts, np.int64), np.array([len(s) for s in segments], np.int64)


def elbow_rotation_performance(rng: np.random.Generator, *, model=None,
                               noise_deg: float = 1.5):
    """A second performer's "two elbow rotation" inside a longer sequence
    (the D-TwoElbRot of Figure 3.20, made up): a right-hand wave, both arms
    raised sideways with the elbows bent up, the elbows rotated forward to
    55 degrees of shoulder abduction over 21 frames (the bundled
    ``two-elbow-rotation`` fixture: 60 degrees over 14) and partly back, arms
    down, then the left arm raised forward; tracking noise on every angle.

    Parameters
    ----------
    rng : numpy.random.Generator
    model : BodyModel, optional
        For the joint positions (default: the default adult).
    noise_deg : float
        Standard deviation of the noise added to every angle, degrees.

    Returns
    -------
    poses : (T, 22) float64, mm and degrees
    joints : (T, 15, 3) float64, mm
    forward : (int, int)
        First and last frame of the forward rotation.
    """
    from hiatrack.body.model import default_model
    from hiatrack.synth.motion import Motion, MotionKey, PersonMotion

    model = default_model() if model is None else model
    down = {"l_shoulder_elevation": 6.0, "r_shoulder_elevation": 6.0, "l_shoulder_abduction": 0.0,
            "r_shoulder_abduction": 0.0, "l_shoulder_twist": 0.0, "r_shoulder_twist": 0.0,
            "l_elbow_flexion": 5.0, "r_elbow_flexion": 5.0, "l_hip_elevation": 3.0,
            "r_hip_elevation": 3.0, "torso_elevation": 0.0}
    raised = {f"{s}_{n}": v for s in "lr" for n, v in (
        ("shoulder_elevation", 90.0), ("shoulder_abduction", 0.0), ("shoulder_twist", -90.0),
        ("elbow_flexion", 90.0))}
    keys = [MotionKey(0, down),
            MotionKey(12, {"r_shoulder_elevation": 105.0, "r_shoulder_abduction": 15.0,
                           "r_shoulder_twist": -90.0, "r_elbow_flexion": 85.0})]
    for i, f in enumerate(range(15, 30, 3)):
        keys.append(MotionKey(f, {"r_elbow_flexion": 50.0 if i % 2 == 0 else 115.0}))
    keys += [MotionKey(34, dict(down)),
             MotionKey(44, dict(raised)),
             MotionKey(48, {"l_shoulder_abduction": 0.0, "r_shoulder_abduction": 0.0,
                            "torso_elevation": 0.0}),
             MotionKey(69, {"l_shoulder_abduction": 55.0, "r_shoulder_abduction": 55.0,
                            "torso_elevation": -3.5}),
             MotionKey(88, {"l_shoulder_abduction": 12.0, "r_shoulder_abduction": 12.0,
                            "torso_elevation": -0.8}),
             MotionKey(100, dict(down)),
             MotionKey(114, {"l_shoulder_elevation": 80.0, "l_shoulder_abduction": 90.0,
                             "l_elbow_flexion": 20.0}),
             MotionKey(128, dict(down)),
             MotionKey(139, dict(down))]
    motion = Motion(25.0, 140, (PersonMotion(tuple(keys), name="D", on_floor=True),), "cubic",
                    "d-two-elbow-rotation")
    poses = motion.poses(model)[0]
    poses[:, 3:] += rng.normal(0.0, noise_deg, poses[:, 3:].shape)
    return poses, model.joints(poses), (48, 69)
