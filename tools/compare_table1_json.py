#!/usr/bin/env python3
"""Compares two table1.json files (e.g. a local and a `--executor slurm` run of
scripts/table1.rhai), leaving out what depends on the machine and the output
folder: times (wall, train, adapt, eval, per-problem times, finish time, the
machine line) and checkpoint paths. Prints every other difference; exit 1 if
there is any.

    python3 tools/compare_table1_json.py A/table1.json B/table1.json
"""
import json
import sys

IGNORED = ("time", "wall", "elapsed", "finished", "hours", "_h", "machine", "checkpoint")


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not any(t in k for t in IGNORED)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


def compare(x, y, path, out):
    if type(x) is not type(y):
        out.append((path, x, y))
    elif isinstance(x, dict):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                out.append((f"{path}/{k}", x.get(k, "<missing>"), y.get(k, "<missing>")))
            else:
                compare(x[k], y[k], f"{path}/{k}", out)
    elif isinstance(x, list):
        if len(x) != len(y):
            out.append((path, f"{len(x)} items", f"{len(y)} items"))
        else:
            for i, (u, w) in enumerate(zip(x, y)):
                compare(u, w, f"{path}[{i}]", out)
    elif x != y:
        out.append((path, x, y))


def main():
    a, b = (json.load(open(p)) for p in sys.argv[1:3])
    diffs = []
    compare(strip(a), strip(b), "", diffs)
    rows = a.get("rows", [])
    print(f"{len(diffs)} differences (times and checkpoint paths aside)")
    for path, x, y in diffs:
        where = ""
        if path.startswith("/rows["):
            r = rows[int(path[6:path.index("]")])]
            where = f"  ({r.get('budget', '')}, {r.get('setting', '')} {r.get('system', '')})"
        print(f"  {path}: {x} vs {y}{where}")
    sys.exit(1 if diffs else 0)


if __name__ == "__main__":
    main()
