"""``make bench``: continuous DTW matching speed (§3.6), frames per second.

A stream of 100,000 frames with 8 features (a smooth random motion holding
three replays of the template) and a 40-frame template; at every frame the
best match ending there, searched back over N = 2M - 1 = 79 frames. Printed,
side by side: frames per second of the plain matcher (one full DTW with
back-tracking per frame, timed on the first frames and extrapolated), the
fast ones in numpy (every window side by side, ``"windows"``, for the start
weight of eq. 3.19 as printed; one incremental pass, ``"incremental"``, for
the unit start weight) and compiled with numba (``engine="numba"``, the same
two algorithms; the default ``"fast"`` engine where numba is installed), the
§3.6 speed-ups (pruning, every t*-th frame), and, when ``dtaidistance`` is
installed, its C subsequence alignment on the same data (the matching
function only: no start frames). Every numba result is checked equal, bit
for bit, to the numpy engine's on the whole stream, and the unpruned ones
to the plain matcher on the frames it ran. The numba kernels' compilation
(or loading from numba's cache) is timed apart, on a short stream. Single
process, one thread; best of ``--repeat`` runs.

Usage: python bench/bench_dtw.py [--frames T] [--plain-frames P] [--repeat R]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def _same(a, b, frames=None):
    import numpy as np

    n = len(a.dissimilarity) if frames is None else frames
    return (np.array_equal(a.dissimilarity[:n], b.dissimilarity[:n], equal_nan=True)
            and np.array_equal(a.cost[:n], b.cost[:n], equal_nan=True)
            and np.array_equal(a.start[:n], b.start[:n])
            and np.array_equal(a.evaluated[:n], b.evaluated[:n]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--features", type=int, default=8)
    ap.add_argument("--template", type=int, default=40)
    ap.add_argument("--plain-frames", type=int, default=1500,
                    help="frames the plain matcher is timed on (it is slow)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hiatrack.recognition import StreamConfig, match_stream
    from hiatrack.recognition.stream import compiled_kernels
    from hiatrack.recognition.synthetic import smooth_random, stream_with_occurrences

    rng = np.random.default_rng(0)
    M, k, T = args.template, args.features, args.frames
    tmpl = smooth_random(rng, M, k, key_every=10)
    X, _, _ = stream_with_occurrences(rng, tmpl, T, (0.6, 1.0, 1.8))
    P = min(args.plain_frames, T)
    numba = compiled_kernels() is not None
    print(f"stream {T} frames x {k} features, template {M} frames, window {2 * M - 1}")
    if numba:
        import numba as nb

        t0 = time.perf_counter()
        for sw in ("eq3.19", "unit"):
            match_stream(tmpl, X[:300], config=StreamConfig(start_weight=sw, engine="numba",
                                                             prune_above=0.1))
            match_stream(tmpl, X[:300], config=StreamConfig(start_weight=sw, engine="numba"))
        print(f"numba {nb.__version__}: first calls (compilation or cache load) "
              f"{time.perf_counter() - t0:.1f} s, not counted below")
    else:
        print("numba: not installed (pip install numba to compare)")
    print(f"{'matcher':<40} {'numpy f/s':>11} {'numba f/s':>11} {'x plain':>8} {'x numpy':>8}"
          f"  equal")
    rows = {}
    for sw, algorithm in (("eq3.19", "windows"), ("unit", "incremental")):
        plain_s, plain = _best(lambda sw=sw: match_stream(
            tmpl, X[:P], config=StreamConfig(start_weight=sw, engine="plain")), 1)
        plain_fps = P / plain_s
        print(f"{'plain, start weight ' + sw:<40} {plain_fps:11.0f} {'':>11} {1.0:8.1f}")
        variants = ((f"{algorithm}, start weight {sw}", {}),
                    ("  + pruning above D = 0.1", {"prune_above": 0.1}),
                    ("  + every 4th frame (t* = 4)", {"every": 4}))
        for label, extra in variants:
            numpy_s, numpy_m = _best(lambda sw=sw, extra=extra, algorithm=algorithm: match_stream(
                tmpl, X, config=StreamConfig(start_weight=sw, engine=algorithm, **extra)),
                args.repeat)
            if "prune_above" in extra:
                label += f" ({numpy_m.evaluated.mean():.0%} matched)"
            if not numba:
                print(f"{label:<40} {T / numpy_s:11.0f} {'-':>11} "
                      f"{T / numpy_s / plain_fps:8.1f}")
                continue
            numba_s, numba_m = _best(lambda sw=sw, extra=extra: match_stream(
                tmpl, X, config=StreamConfig(start_weight=sw, engine="numba", **extra)),
                args.repeat)
            same = _same(numba_m, numpy_m) and (bool(extra) or _same(numba_m, plain, P))
            rows[f"{label.strip()}" + ("" if label.startswith(algorithm) else f", {sw}")] = (
                T / numba_s)
            print(f"{label:<40} {T / numpy_s:11.0f} {T / numba_s:11.0f} "
                  f"{T / numba_s / plain_fps:8.1f} {numpy_s / numba_s:8.1f}  {same}")
    try:
        from dtaidistance.subsequence.dtw import subsequence_alignment
    except ImportError:
        print("dtaidistance: not installed (pip install dtaidistance to compare)")
        return 0
    import dtaidistance

    def dtai():
        sa = subsequence_alignment(tmpl, X, use_c=True)
        sa.align()
        return sa.matching_function()

    dtai(), _best(dtai, 1)                  # load the C library first
    dtai_s, _ = _best(dtai, args.repeat)
    label = f"dtaidistance {dtaidistance.__version__} subsequence (C)"
    print(f"{label:<40} {T / dtai_s:11.0f}   (matching function only, no start frames)")
    print("numba against dtaidistance:")
    for name, fps in rows.items():
        print(f"  {name:<50} {fps / (T / dtai_s):6.2f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
