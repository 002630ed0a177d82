#!/usr/bin/env python3
"""Lists the rhplan recordings a `rerun server -d DIR` serves, filtered by
their recording properties (`__properties/rhplan`).

Usage: catalog.py [--url rerun+http://127.0.0.1:51234] [--dataset NAME]
                  [--where FIELD=VALUE]...

FIELD is one of scenario, seed, policy, result, steps, level_set_updates,
matching_failures, collisions. Prints one line per recording: its segment
id (the recording id), its name and its properties. Needs
`rerun-sdk[datafusion]==0.36.3` (the catalog client uses datafusion).
"""

import argparse
import sys

FIELDS = [
    "scenario",
    "seed",
    "policy",
    "result",
    "steps",
    "level_set_updates",
    "matching_failures",
    "collisions",
]
NUMERIC = {"seed", "steps", "level_set_updates", "matching_failures", "collisions"}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="rerun+http://127.0.0.1:51234")
    ap.add_argument("--dataset", help="default: the server's only dataset")
    ap.add_argument("--where", action="append", default=[], metavar="FIELD=VALUE")
    a = ap.parse_args()
    try:
        import pyarrow as pa
        from datafusion import col, functions as F, lit
        import rerun.catalog as catalog
    except ImportError as e:
        print(f"catalog.py: {e}; pip install 'rerun-sdk[datafusion]==0.36.3'", file=sys.stderr)
        return 2
    client = catalog.CatalogClient(a.url)
    names = client.dataset_names()
    name = a.dataset or (names[0] if len(names) == 1 else None)
    if name not in names:
        print(f"catalog.py: pick a dataset with --dataset: {names}", file=sys.stderr)
        return 2
    df = client.get_dataset(name).segment_table()
    for w in a.where:
        field, _, value = w.partition("=")
        if field not in FIELDS or not value or (field in NUMERIC and not value.isdigit()):
            print(f"catalog.py: --where {w}: expected FIELD=VALUE, FIELD one of {FIELDS}", file=sys.stderr)
            return 2
        # The counts are UInt64 (as rhplan logs them), the rest text.
        v = pa.scalar(int(value), type=pa.uint64()) if field in NUMERIC else value
        df = df.filter(F.array_has(col(f"property:rhplan:{field}"), lit(v)))
    columns = ["rerun_segment_id", "property:RecordingInfo:name"] + [
        f"property:rhplan:{f}" for f in FIELDS
    ]
    rows = df.select(*columns).to_pylist()
    for r in sorted(rows, key=lambda r: r["rerun_segment_id"]):
        first = lambda v: v[0] if isinstance(v, list) and v else v
        props = " ".join(f"{f}={first(r[f'property:rhplan:{f}'])}" for f in FIELDS)
        print(f"{r['rerun_segment_id']}  {first(r['property:RecordingInfo:name'])}  {props}")
    print(f"{len(rows)} recording{'' if len(rows) == 1 else 's'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
