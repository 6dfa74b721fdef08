#!/usr/bin/env python3
"""Compares two directories of eval reports problem by problem: solved, valid,
stop reason, search effort, paper effort, skeletons, motion calls, plan length."""
import json, sys, os
a, b = sys.argv[1], sys.argv[2]
keys = ["solved", "valid", "stop", "search_effort", "paper_effort", "skeletons", "motion_calls", "plan_steps"]
n = diff = 0
for f in sorted(os.listdir(a)):
    if not f.endswith(".json"):
        continue
    ra, rb = json.load(open(os.path.join(a, f))), json.load(open(os.path.join(b, f)))
    for x, y in zip(ra["results"], rb["results"]):
        n += 1
        d = [k for k in keys if x.get(k) != y.get(k)]
        if d or x["problem"] != y["problem"]:
            diff += 1
            print(f, x["problem"], {k: (x.get(k), y.get(k)) for k in d})
    print(f"{f}: solved {ra['solved']} / {rb['solved']} of {ra['problems']}, validator rejections {ra['validator_rejections']} / {rb['validator_rejections']}")
print(f"{n} problems, {diff} differ")
