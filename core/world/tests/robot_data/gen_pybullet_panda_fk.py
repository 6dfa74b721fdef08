#!/usr/bin/env python3
"""Reference link frames of pybullet's own franka_panda/panda.urdf (pybullet 3.2.7),
for tests/robot.rs::panda_urdf_matches_pybullets_panda: our assets/panda.urdf is
written from Franka's DH parameters and must reproduce these frames.
Usage: python3 gen_pybullet_panda_fk.py > pybullet_panda_fk.json"""
import json, os, random

import pybullet as p
import pybullet_data

p.connect(p.DIRECT)
urdf = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
robot = p.loadURDF(urdf, useFixedBase=True)
names = {p.getJointInfo(robot, j)[12].decode(): j for j in range(p.getNumJoints(robot))}
arm = [j for j in range(p.getNumJoints(robot)) if p.getJointInfo(robot, j)[1].decode().startswith("panda_joint") and p.getJointInfo(robot, j)[2] == p.JOINT_REVOLUTE]
limits = [p.getJointInfo(robot, j)[8:10] for j in arm]
rng = random.Random(17)
out = {"urdf": "pybullet_data/franka_panda/panda.urdf", "joint_limits": limits, "configs": []}
for _ in range(30):
    q = [rng.uniform(lo, hi) for lo, hi in limits]
    for j, v in zip(arm, q):
        p.resetJointState(robot, j, v)
    links = {}
    for name in [f"panda_link{k}" for k in range(1, 8)] + ["panda_hand"]:
        s = p.getLinkState(robot, names[name], computeForwardKinematics=True)
        links[name] = {"position": list(s[4]), "quaternion_xyzw": list(s[5])}
    out["configs"].append({"q": q, "links": links})
print(json.dumps(out, indent=1))
