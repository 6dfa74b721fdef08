#!/usr/bin/env python3
"""Paired comparison of learned rows against a baseline on the same problems.

    python3 tools/paired_test.py DIR BASELINE ROW [ROW ...]

DIR holds eval reports PREFIX_eval_TASK.json (tools/eval_learned.sh, `metatamp
eval --json`); BASELINE and each ROW are prefixes (e.g. handcrafted3,
ad3_15k_s0). For every problem (matched by task and problem seed) the
difference is the rows' mean solve indicator (solved and valid) minus the
baseline's; prints the mean difference, its standard error over problems and
their ratio, and the discordant counts (problems one side solves and the
other not, per row). Problems missing from any report are an error.
"""
import glob, json, math, os, sys


def solved(prefix):
    out = {}
    for f in sorted(glob.glob(prefix + "_eval_*.json")):
        for r in json.load(open(f))["results"]:
            p = r["problem"]
            out[(p["task"], p["seed"])] = 1.0 if (r["solved"] and r.get("valid", True)) else 0.0
    if not out:
        sys.exit(f"no reports {prefix}_eval_*.json")
    return out


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    d, base, rows = sys.argv[1], sys.argv[2], sys.argv[3:]
    b = solved(os.path.join(d, base))
    rs = [solved(os.path.join(d, r)) for r in rows]
    for r, name in zip(rs, rows):
        if set(r) != set(b):
            sys.exit(f"{name} and {base} cover different problems")
    diffs = [sum(r[k] for r in rs) / len(rs) - b[k] for k in sorted(b)]
    n = len(diffs)
    mean = sum(diffs) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in diffs) / (n - 1))
    se = sd / math.sqrt(n)
    print(f"{n} problems; rows {', '.join(rows)} against {base}")
    print(f"mean paired difference {100 * mean:+.1f} points, SE {100 * se:.1f}, {mean / se if se else float('inf'):.1f} SE")
    for r, name in zip(rs, rows):
        win = sum(1 for k in b if r[k] > b[k])
        loss = sum(1 for k in b if r[k] < b[k])
        print(f"  {name}: solves {win} problems {base} does not, misses {loss} it solves")


if __name__ == "__main__":
    main()
