"""Print the science-regression table and hold it against the stored one.

    python benchmarks/science_regression.py --out RUNS_DIR          # run/resume, compare
    python benchmarks/science_regression.py --out RUNS_DIR --rebase # store as the new table

Runs 2 cases x 3 seeds at 1,000 disks (voidfabric.testing.regression); exits 1 when a
quantity's seed mean differs from the stored one by more than two samples of the same science
do (Welch's test, a 5 % false-alarm rate for the whole table). Minutes of CPU; resumable.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from voidfabric.testing import regression as R

TABLE = Path(__file__).resolve().parents[1] / "tests" / "data" / "science_regression.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="study folder for the runs (resumable)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--rebase", action="store_true", help="store the measurement as the table")
    ap.add_argument("--note", default="the package's default protocol")
    args = ap.parse_args()
    m = R.measure(args.out, workers=args.workers)
    print(f"{'case':<11} {'quantity':<12} {'mean':>10} {'95 % interval':>24}")
    for case, qs in m.items():
        for q, iv in qs.items():
            ivs = (f"[{iv['lo']:.5g}, {iv['hi']:.5g}]" if math.isfinite(iv["lo"]) else "-")
            print(f"{case:<11} {q:<12} {iv['mean']:>10.5g} {ivs:>24}")
    if args.rebase:
        R.write_table(TABLE, m, args.note)
        print(f"stored as {TABLE}")
        return 0
    dev = R.compare(m, R.read_table(TABLE))
    for d in dev:
        print(f"MOVED: {d}")
    print("science regression: " + ("holds" if not dev else f"{len(dev)} quantity(ies) moved"))
    return 1 if dev else 0


if __name__ == "__main__":
    sys.exit(main())
