"""Experiment 28's paired tests, from a sweep's journals (`haptic-twin sweep --out DIR`):
at each point, each policy's successes and, for each pair of policies, the trials only
one of them won with the exact McNemar p (two-sided binomial on the discordant pairs).
Reads DIR/points/*/trials/*.json; writes nothing.

    python3 paired.py DIR [FIRST SECOND]...   # default pairs: teacher/baseline, student/baseline
"""

import glob
import json
import math
import os
import sys


def mcnemar(b, c):
    """Two-sided exact McNemar p for b and c discordant pairs."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def main():
    out = sys.argv[1]
    rest = sys.argv[2:]
    pairs = [tuple(rest[i : i + 2]) for i in range(0, len(rest), 2)] or [
        ("teacher", "baseline"),
        ("student", "baseline"),
    ]
    for point in sorted(glob.glob(os.path.join(out, "points", "*"))):
        runs = {}
        label = None
        for f in sorted(glob.glob(os.path.join(point, "trials", "[0-9]*.json"))):
            e = json.load(open(f))
            runs[(e["policy"], e["task"], e["trial"])] = e["success"]
            label = ",".join(f"{k}={float(v):g}" for k, v in e.get("perturbation", [])) or "nominal"
        policies = sorted({k[0] for k in runs})
        counts = " ".join(
            f"{p} {sum(v for k, v in runs.items() if k[0] == p)}" for p in policies
        )
        tests = []
        for a, b in pairs:
            keys = [k[1:] for k in runs if k[0] == a]
            only_a = sum(runs[(a,) + k] and not runs[(b,) + k] for k in keys)
            only_b = sum(runs[(b,) + k] and not runs[(a,) + k] for k in keys)
            tests.append(f"{a}>{b} {only_a}:{only_b} p={mcnemar(only_a, only_b):.3g}")
        print(f"{os.path.basename(point)} {label:16s} {counts} | " + " | ".join(tests))


if __name__ == "__main__":
    main()
