"""Map the (e, Z) region the two-target preparation reaches, and draw it.

    python benchmarks/reachable_states.py --n 1000 --out DIR   # DIR/reachable_states.{json,png}

Each point: the cloud of the Dr62 preset compacted with friction mu to OCR x 100 kPa, back to
100 kPa, re-equilibrated at the shearing friction (voidfabric.protocols.prepare.targets.
reachable_states). Minutes of CPU at 1,000 disks; the JSON is written after every point, and
points already in it are not run again.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd

from voidfabric.config import RunConfig
from voidfabric.plots.study import reachable_states_figure
from voidfabric.plots.style import save_figure
from voidfabric.protocols.prepare.targets import reachable_states

FRICTIONS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
RATIOS = (1.0, 10.0, 100.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", required=True)
    ap.add_argument("--target", action="append", default=[], metavar="LABEL:E:Z",
                    help="a state to mark, e.g. 'published Dr62:0.2137:3.36'")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = out / "reachable_states.json"
    pts = json.loads(store.read_text()) if store.exists() else []
    cfg = RunConfig.from_preset("Dr62", particles=args.n, seed=args.seed, threads=1)
    for ocr in RATIOS:
        for mu in FRICTIONS:
            if any(p["ocr"] == ocr and p["friction"] == mu for p in pts):
                continue
            t0 = time.perf_counter()
            pts += reachable_states(cfg, [mu], [ocr])
            pts[-1]["wall_s"] = time.perf_counter() - t0
            store.write_text(json.dumps(pts, indent=1))
            print(json.dumps(pts[-1]), flush=True)
    targets = []
    for t in args.target:
        label, e, z = t.rsplit(":", 2)
        targets.append((label, float(e), float(z)))
    fig = reachable_states_figure(pd.DataFrame(pts), targets)
    save_figure(fig, out / "reachable_states", formats=("png",))
    print(f"figure: {out / 'reachable_states.png'}")


if __name__ == "__main__":
    main()
