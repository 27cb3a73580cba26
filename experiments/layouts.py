"""How often an evolution's padded layout must change, for several `max_growth` settings.

Replays the newborns of each generation of evolution results directories through
`lsevo.sim.union.grown` (no simulation) and counts, per setting, the generations that need a new
layout (each one compiles the batched simulation anew) and the cost of a physics step of the
layout used relative to the newborns' own union (dofs + candidate floor contacts,
lsevo.sim.union.Cost). The bodies are those the run made; with another setting a real run would
make slightly different ones (padding changes float rounding, and so learning).

    python experiments/layouts.py DIR [DIR ...] [--growth 0,0.25,0.5,1,inf] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from lsevo.experiment import config
from lsevo.robots.body import parse
from lsevo.sim import union
from lsevo.sim.config import SimConfig
from lsevo.store import generations


def replay(out: str, max_growth: float) -> dict:
    """New layouts and cost ratios of a directory's generations under one setting."""
    manifest = generations.read_manifest(Path(out))
    sim = SimConfig.from_dict(manifest["config"]["simulation"], out)
    layout, new, ratios = None, 0, []
    for record in generations.read(out):
        bodies = [parse(b["body"]) for b in record["born"]]
        grown = union.grown(layout, bodies, sim, max_growth)
        new += grown != layout
        own = union.costs(bodies, sim)[0].total
        ratios.append(grown.cost.total / own)
        layout = grown
    return {
        "max_growth": config.waste_to_data(max_growth),
        "generations": len(ratios),
        "new_layouts": int(new),
        "cost_ratio_mean": float(np.mean(ratios)),
        "cost_ratio_max": float(np.max(ratios)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", metavar="DIR")
    parser.add_argument("--growth", default="0,0.25,0.5,1,inf")
    parser.add_argument("--out", metavar="FILE.json")
    args = parser.parse_args()
    growths = [math.inf if g == "inf" else float(g) for g in args.growth.split(",")]
    rows = [{"dir": d, **replay(d, g)} for d in args.dirs for g in growths]
    print(f"{'directory':40} {'max_growth':>10} {'new layouts':>12} {'cost mean':>10} {'max':>6}")
    for r in rows:
        print(
            f"{r['dir']:40} {r['max_growth']!s:>10} {r['new_layouts']:>5} of {r['generations']:<4}"
            f" {r['cost_ratio_mean']:>10.2f} {r['cost_ratio_max']:>6.2f}"
        )
    if args.out:
        with open(args.out, "w") as file:
            json.dump(rows, file, indent=1)


if __name__ == "__main__":
    main()
