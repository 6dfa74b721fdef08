#!/usr/bin/env python3
"""Table rows of docs/results.md from the saved `metatamp eval --json` reports.

usage: tools/table_rows.py [DIR]   (default docs/data/issue14)

Each row is one system on the same 150 problems (50 per evaluation task,
files `<row>_<task>.json` or `t_<strategy>_<objects>_<task>_comp.json`):
solved per task, solve % ± binomial standard error, mean search effort in
this project's units and in the paper's words, the share of first
placements in the back half of the goal table, the share of side grasps
facing away from the nearest neighbour, validator rejections.
"""
import json
import math
import os
import sys

TASKS = ["eval_cyl_mid", "eval_bowl_large", "eval_mix_all"]


def row(label, files):
    per, solved, n, eff, peff, back, away, rej = [], 0, 0, 0.0, 0.0, [0, 0], [0, 0], 0
    for f in files:
        d = json.load(open(f))
        per.append(f"{d['solved']}/{d['problems']}")
        solved += d["solved"]
        n += d["problems"]
        eff += d["search_effort"] * d["problems"]
        peff += d["paper_effort"] * d["problems"]
        back[0] += d["first_place_back"][0]
        back[1] += d["first_place_back"][1]
        away[0] += d["side_grasps_away"][0]
        away[1] += d["side_grasps_away"][1]
        rej += d.get("validator_rejections", 0)
    p = solved / n
    share = f"{100 * back[0] / back[1]:.0f} % of {back[1]}" if back[1] else "–"
    side = f"{100 * away[0] / away[1]:.0f} % of {away[1]}" if away[1] else "–"
    return f"| {label} | {' / '.join(per)} | {100 * p:.1f} ± {100 * math.sqrt(p * (1 - p) / n):.1f} | {eff / n:.1f} | {peff / n:.1f} | {share} | {side} | {rej} |"


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else "docs/data/issue14"
    rows = [(f"{s} {k}", [f"t_{s}_{k}_{t}_comp.json" for t in TASKS]) for k in (1, 3) for s in ("random", "handcrafted")]
    names = sorted({f.rsplit("_eval_", 1)[0] for f in os.listdir(d) if "_eval_" in f and not f.startswith("t_")})
    rows += [(name, [f"{name}_{t}.json" for t in TASKS]) for name in names]
    print("| row | solved cyl / bowl / mix | solve % | effort | paper's measure | first placement at the back | side grasps facing away | validator rejections |")
    print("|---|---|---|---|---|---|---|---|")
    for label, files in rows:
        paths = [os.path.join(d, f) for f in files]
        if all(os.path.exists(p) for p in paths):
            print(row(label, paths))


if __name__ == "__main__":
    main()
