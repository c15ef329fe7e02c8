"""Detection of a template replayed at other speeds in a random-pose stream
(``make experiments``; the acceptance figures of issue 7).

For each seed: a 40-frame template of 8 features (a smooth random movement,
normalized units), a 4000-frame stream that moves smoothly between random
key poses within the joint limits, one replay of the template at each of
the speeds 0.6x … 1.8x blended into it, Gaussian noise on everything.
``hiatrack.recognition.match_stream`` + ``detect`` (threshold 0.1, non-maximum
suppression). Printed per speed and start weight: occurrences found, the
largest and mean start error (frames), D at the detections; then false
detections and the smallest D away from the replays.

Usage: python experiments/recognition_synthetic_streams.py [--seeds N] [--noise S ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEEDS = (0.6, 0.8, 1.0, 1.25, 1.5, 1.8)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.02, 0.04])
    ap.add_argument("--threshold", type=float, default=0.1)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hiatrack.recognition import StreamConfig, detect, match_stream
    from hiatrack.recognition.synthetic import smooth_random, stream_with_occurrences

    M, k, T = 40, 8, 4000
    print(f"template {M} frames x {k} features; stream {T} frames; {args.seeds} seeds; "
          f"threshold {args.threshold}")
    for noise in args.noise:
        for sw in ("eq3.19", "unit"):
            found = {v: [] for v in SPEEDS}
            false, background = 0, []
            for seed in range(args.seeds):
                rng = np.random.default_rng(seed)
                tmpl = smooth_random(rng, M, k, key_every=10)
                X, starts, lengths = stream_with_occurrences(rng, tmpl, T, SPEEDS, noise=noise)
                m = match_stream(tmpl, X, config=StreamConfig(start_weight=sw))
                dets = detect(m.dissimilarity, m.start, args.threshold)
                matched = set()
                for v, s, L in zip(SPEEDS, starts, lengths):
                    hits = [d for d in dets if d.start <= s + L - 1 and d.end >= s]
                    if hits:
                        best = min(hits, key=lambda d: abs(d.start - s))
                        matched.add(best)
                        found[v].append((best.start - s, best.dissimilarity))
                false += len(set(dets) - matched)
                away = np.ones(T, bool)
                for s, L in zip(starts, lengths):
                    away[max(0, s - M):s + L + M] = False
                background.append(np.nanmin(m.dissimilarity[away]))
            print(f"\nnoise {noise}, start weight {sw}")
            print(f"{'speed':>6} {'found':>7} {'max |ds|':>9} {'mean |ds|':>10} {'D mean':>8} "
                  f"{'D max':>7}")
            for v in SPEEDS:
                err = np.array([e for e, _ in found[v]])
                D = np.array([d for _, d in found[v]])
                if len(err):
                    print(f"{v:6.2f} {len(err):3d}/{args.seeds:<3d} {np.abs(err).max():9d} "
                          f"{np.abs(err).mean():10.2f} {D.mean():8.4f} {D.max():7.4f}")
                else:
                    print(f"{v:6.2f} {0:3d}/{args.seeds:<3d}")
            print(f"false detections: {false}; smallest D away from the replays: "
                  f"{min(background):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
