#!/usr/bin/env python3
"""The quality suite's compact tables (docs/quality.md) from lhvis_quality's JSON.

usage: compact_table.py quality.json METHOD[,METHOD...]
       compact_table.py a.json:TAG,b.json:TAG METHOD@TAG[,METHOD@TAG...]

One row per case, one column per method; each cell: own / boundaries, min purity, min coverage,
min visibility, with a check mark where the case meets every target of issue 13 (every true
boundary its own unit, purity >= 0.9, coverage >= 0.8, visibility >= 0.05). The last row counts
the cases that meet them. With several files (runs at other sizes: lhvis_quality --side N), each
file gets a tag and each column names its method and the file's tag.
"""
import json
import sys


def meets(r):
    return r["all_own"] and r["min_purity"] >= 0.9 and r["min_coverage"] >= 0.8 and r["min_visibility"] >= 0.05


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    files = sys.argv[1].split(",")
    methods = sys.argv[2].split(",")
    cases = []
    cell = {}
    for f in files:
        path, tag = (f.rsplit(":", 1) + [None])[:2] if len(files) > 1 else (f, None)
        for r in json.load(open(path)):
            if r["case"] not in cases:
                cases.append(r["case"])
            cell[(r["case"], r["method"] if tag is None else r["method"] + "@" + tag)] = r
    print("| case | " + " | ".join(methods) + " |")
    print("|---|" + "---|" * len(methods))
    met = {m: 0 for m in methods}
    for c in cases:
        row = []
        for m in methods:
            r = cell.get((c, m))
            if r is None:
                row.append("")
                continue
            own = sum(1 for b in r["boundaries"] if b["own"])
            ok = meets(r)
            met[m] += ok
            row.append("{}/{} · {:.2f} · {:.2f} · {:.3f}{}".format(own, len(r["boundaries"]), r["min_purity"],
                                                                  r["min_coverage"], r["min_visibility"],
                                                                  " ✓" if ok else ""))
        print("| {} | {} |".format(c, " | ".join(row)))
    print("| **cases meeting every target** | " + " | ".join("**{}/{}**".format(met[m], len(cases)) for m in methods) + " |")


if __name__ == "__main__":
    main()
