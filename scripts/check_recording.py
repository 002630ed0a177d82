#!/usr/bin/env python3
"""Checks an rhplan recording with the real Rerun tools.

Usage: check_recording.py RECORDING.rrd [--summary SUMMARY.json] [--rerun PATH]

Runs `rerun rrd print` on the file and checks that every entity path of the
recording contract in ARCHITECTURE.md is present (the value layers as tiles
below their paths). With --summary it also checks that there is one local
trajectory (`world/plan/local`) per step and one `world/level_set`
image per level-set computation. Exits 1 with a list of what is wrong.
"""

import argparse
import json
import re
import subprocess
import sys
from collections import Counter

# The recording contract (ARCHITECTURE.md), kept here on purpose rather than
# read from the code: a renamed path in the code must fail this check.
REQUIRED = [
    "world/level_set/gradient",
    "world/plan/global",
    "world/plan/local",
    "world/plan/rejected",
    "world/plan/terminal_gradient",
    "world/vehicle",
    "world/vehicle/track",
    "world/sensor/scan",
    "world/events/level_set_updates",
    "world/start",
    "world/goal",
    "events/matching",
    "plots/matching/margin",
    "plots/matching/attempts",
    "plots/matching/zero",
    "plots/matching/symlog/margin",
    "plots/matching/symlog/attempts",
    "plots/matching/angle_deg",
    "state/matching",
    "plots/watchdog/fell",
    "plots/watchdog/need",
    "plots/global_path/band_m",
    "world/plan/candidates",
    "world/plan/trail",
    "plots/optimizer/winner",
    "plots/inequality/margin",
    "plots/inequality/rate",
    "plots/inequality/q",
    "plots/inequality/q_along_plan",
    "meta/scenario",
    "meta/summary",
    "meta/track",
    "meta/track_rows",
    # Rerun's recording properties: scenario, seed, policy, result, steps,
    # level-set updates (what `rerun server -d DIR` lists per recording).
    "__properties/rhplan",
]
REQUIRED_PREFIXES = [
    "plots/timing/",
    "plots/cost/",
    # The picture layers: PNG tiles at LAYER/tile_R_C (≤ 2048 px a side),
    # with LAYER/overview when the map needs more than one tile.
    "world/imagery/tile_",
    "world/map/prior/tile_",
    "world/map/belief/tile_",
    "world/map/truth/tile_",
    "world/map/unseen/tile_",
    "world/level_set/tile_",
    # The value layers: DepthImage tiles at LAYER/tile_R_C.
    "world/values/q_level_set/tile_",
    "world/values/risk/tile_",
    "world/values/belief/land/tile_",
    "world/values/belief/water/tile_",
    "world/values/belief/unknown/tile_",
]

CHUNK = re.compile(r"^Chunk\(.*?\) with (\d+) rows .*? - /(\S*) - ")


def rows_per_path(rerun: str, rrd: str) -> Counter:
    out = subprocess.run(
        [rerun, "rrd", "print", rrd], check=True, capture_output=True, text=True
    ).stdout
    # The blueprint's chunks are printed too, but their paths (view/…,
    # container/…, *_panel) never collide with the recording's.
    rows: Counter = Counter()
    for line in out.splitlines():
        m = CHUNK.match(line)
        if m:
            rows[m.group(2)] += int(m.group(1))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--summary")
    ap.add_argument("--rerun", default="rerun")
    a = ap.parse_args()

    rows = rows_per_path(a.rerun, a.rrd)
    problems = [f"missing entity path {p}" for p in REQUIRED if rows[p] == 0]
    for pre in REQUIRED_PREFIXES:
        if not any(p.startswith(pre) for p in rows):
            problems.append(f"no entity under {pre}")
    if a.summary:
        with open(a.summary) as f:
            s = json.load(f)
        if rows["world/plan/candidates"] != s["steps"]:
            problems.append(
                f"world/plan/candidates has {rows['world/plan/candidates']} rows for {s['steps']} steps"
            )
        if rows["world/plan/local"] != s["steps"]:
            problems.append(
                f"world/plan/local has {rows['world/plan/local']} rows for {s['steps']} steps"
            )
        # Q's picture: each tile logged at the start and again only when
        # it changed, so no tile more than once per computation.
        ls = [n for p, n in rows.items() if re.fullmatch(r"world/level_set/tile_\d+_\d+", p)]
        if ls and max(ls) > 1 + s["level_set_updates"]:
            problems.append(
                f"a world/level_set tile has {max(ls)} rows for "
                f"1 + {s['level_set_updates']} computations"
            )
    if problems:
        print(f"{a.rrd}: FAILED", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 1
    print(f"{a.rrd}: {len(rows)} entity paths, all {len(REQUIRED)} contract paths present")
    return 0


if __name__ == "__main__":
    sys.exit(main())
