"""1-nearest-neighbour classification with the DTW of §3.6
(``hiatrack.recognition.classify``; ``make experiments``).

Cylinder-Bell-Funnel (Saito 1994: three shapes with random onset, length and
amplitude in noise; 128 samples), 10 training and 40 test series per class,
univariate; and a multivariate, unequal-length variant (3 channels, each
series resampled to 96-160 samples). Printed: accuracy of 1-NN with this DTW
(both ends fixed) against 1-NN with the Euclidean distance (equal lengths
only), over 3 draws.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cbf(rng, n_per_class, length=128, channels=1, lengths=None):
    import numpy as np

    series, labels = [], []
    t = np.arange(length)
    for label in ("cylinder", "bell", "funnel"):
        for _ in range(n_per_class):
            chans = []
            for _ in range(channels):
                a = int(rng.integers(16, 32))
                b = a + int(rng.integers(32, 96))
                amp = 6 + rng.normal()
                inside = (t >= a) & (t <= b)
                shape = {"cylinder": np.ones(length), "bell": (t - a) / (b - a),
                         "funnel": (b - t) / (b - a)}[label]
                chans.append(amp * shape * inside + rng.normal(0, 1, length))
            x = np.stack(chans, axis=1)
            if lengths is not None:
                n = int(rng.integers(*lengths))
                pos = np.linspace(0, length - 1, n)
                x = np.stack([np.interp(pos, t, x[:, c]) for c in range(channels)], axis=1)
            series.append(x if channels > 1 else x[:, 0])
            labels.append(label)
    return series, labels


def main() -> int:
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hiatrack.recognition import classify

    print(f"{'data':<40} {'DTW 1-NN':>9} {'Euclid 1-NN':>12}")
    for name, kw in (("CBF, univariate, 128 samples", {}),
                     ("CBF, 3 channels, 96-160 samples", dict(channels=3, lengths=(96, 161)))):
        acc, eu = [], []
        for seed in range(3):
            rng = np.random.default_rng(seed)
            train, ytr = cbf(rng, 10, **kw)
            test, yte = cbf(rng, 40, **kw)
            res = classify(train, ytr, test)
            acc.append(np.mean([p == y for p, y in zip(res.labels, yte)]))
            if not kw:
                A, B = np.array(train), np.array(test)
                nearest = np.argmin(((B[:, None] - A[None]) ** 2).sum(-1), axis=1)
                eu.append(np.mean([ytr[n] == y for n, y in zip(nearest, yte)]))
        e = f"{np.mean(eu):.3f}" if eu else "-"
        print(f"{name:<40} {np.mean(acc):9.3f} {e:>12}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
