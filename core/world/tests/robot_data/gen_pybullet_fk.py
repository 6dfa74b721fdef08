#!/usr/bin/env python3
"""Reference FK of assets/iiwa14.urdf (ours, gripper and tool frame included) from pybullet.

Usage (pybullet 3.2.7, numpy):  python3 gen_pybullet_fk.py   (writes pybullet_iiwa14_fk.json here)
pybullet ignores our capsule naming convention (it sees cylinders); only link frames are recorded.
"""
import json, os, random

import pybullet as p

here = os.path.dirname(os.path.abspath(__file__))
urdf = os.path.join(here, "..", "..", "..", "..", "assets", "iiwa14.urdf")
p.connect(p.DIRECT)
robot = p.loadURDF(urdf, useFixedBase=True)
movable = [j for j in range(p.getNumJoints(robot)) if p.getJointInfo(robot, j)[2] != p.JOINT_FIXED]
limits = [p.getJointInfo(robot, j)[8:10] for j in movable]
rng = random.Random(3)
out = {"urdf": "assets/iiwa14.urdf", "generated_by": "gen_pybullet_fk.py (pybullet 3.2.7)", "configs": []}
for _ in range(30):
    q = [rng.uniform(lo, hi) for lo, hi in limits]
    for j, v in zip(movable, q):
        p.resetJointState(robot, j, v)
    links = {}
    for j in range(p.getNumJoints(robot)):
        s = p.getLinkState(robot, j, computeForwardKinematics=True)
        links[p.getJointInfo(robot, j)[12].decode()] = {"position": list(s[4]), "quaternion_xyzw": list(s[5])}
    out["configs"].append({"q": q, "links": links})
json.dump(out, open(os.path.join(here, "pybullet_iiwa14_fk.json"), "w"))
print(sorted(links))
