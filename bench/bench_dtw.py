"""``make bench``: continuous DTW matching speed (§3.6), frames per second.

A stream of 100,000 frames with 8 features (a smooth random motion holding
three replays of the template) and a 40-frame template; at every frame the
best match ending there, searched back over N = 2M - 1 = 79 frames. Printed:
frames per second of the plain matcher (one full DTW with back-tracking per
frame, timed on the first frames and extrapolated), the fast ones (every
window side by side, ``"windows"``, for the start weight of eq. 3.19 as
printed; one incremental pass, ``"incremental"``, for the unit start weight),
the §3.6 pruning speed-up, and, when ``dtaidistance`` is installed, its C
subsequence alignment on the same data (the matching function only: no
start frames). The fast results are checked equal to the plain ones on the
frames the plain one ran. Single process.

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
    from hiatrack.recognition.synthetic import smooth_random, stream_with_occurrences

    rng = np.random.default_rng(0)
    M, k, T = args.template, args.features, args.frames
    tmpl = smooth_random(rng, M, k, key_every=10)
    X, _, _ = stream_with_occurrences(rng, tmpl, T, (0.6, 1.0, 1.8))
    P = min(args.plain_frames, T)
    print(f"stream {T} frames x {k} features, template {M} frames, window {2 * M - 1}")
    print(f"{'matcher':<44} {'frames/s':>12} {'x plain':>8}")
    rows = {}
    for sw in ("eq3.19", "unit"):
        plain_s, plain = _best(lambda sw=sw: match_stream(
            tmpl, X[:P], config=StreamConfig(start_weight=sw, engine="plain")), 1)
        plain_fps = P / plain_s
        rows[sw] = plain_fps
        print(f"{'plain, start weight ' + sw:<44} {plain_fps:12.0f} {1.0:8.1f}")
        fast_s, fast = _best(lambda sw=sw: match_stream(
            tmpl, X, config=StreamConfig(start_weight=sw)), args.repeat)
        same = (np.array_equal(fast.dissimilarity[:P], plain.dissimilarity, equal_nan=True)
                and np.array_equal(fast.start[:P], plain.start))
        print(f"{'fast (' + fast.engine + '), start weight ' + sw:<44} {T / fast_s:12.0f} "
              f"{T / fast_s / plain_fps:8.1f}   equal to plain: {same}")
        prune_s, pruned = _best(lambda sw=sw: match_stream(
            tmpl, X, config=StreamConfig(start_weight=sw, prune_above=0.1)), args.repeat)
        print(f"{'  + pruning above D = 0.1 (' + f'{pruned.evaluated.mean():.0%} matched)':<44} "
              f"{T / prune_s:12.0f} {T / prune_s / plain_fps:8.1f}")
        every_s, _ = _best(lambda sw=sw: match_stream(
            tmpl, X, config=StreamConfig(start_weight=sw, every=4)), args.repeat)
        print(f"{'  + every 4th frame (t* = 4)':<44} {T / every_s:12.0f} "
              f"{T / every_s / plain_fps:8.1f}")
    try:
        from dtaidistance.subsequence.dtw import subsequence_alignment
    except ImportError:
        print("dtaidistance: not installed (pip install dtaidistance to compare)")
        return 0

    def dtai():
        sa = subsequence_alignment(tmpl, X, use_c=True)
        sa.align()
        return sa.matching_function()

    dtai_s, _ = _best(dtai, args.repeat)
    print(f"{'dtaidistance subsequence_alignment (C)':<44} {T / dtai_s:12.0f} "
          f"{T / dtai_s / rows['eq3.19']:8.1f}   (no start frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
