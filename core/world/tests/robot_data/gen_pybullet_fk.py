#!/usr/bin/env python3
"""Reference forward kinematics from pybullet (3.2.7, with numpy), for the robot tests.

    python3 gen_pybullet_fk.py              # pybullet_iiwa14_fk.json: every link frame of our
                                            # assets/iiwa14.urdf (gripper and tool frame included)
                                            # on 30 random configurations (seed 3)
    python3 gen_pybullet_fk.py --kuka 50 7  # pybullet_kuka_iiwa_fk.json: the frames
                                            # lbr_iiwa_link_1..7 of pybullet's own
                                            # pybullet_data/kuka_iiwa/model.urdf on N random
                                            # in-limit configurations (seed SEED)

pybullet ignores our capsule naming convention (it sees cylinders); only link frames are
recorded. Each file is written next to this script.
"""
import json, os, random, sys

import pybullet as p

here = os.path.dirname(os.path.abspath(__file__))
kuka = len(sys.argv) > 1 and sys.argv[1] == "--kuka"
if kuka:
    import pybullet_data

    urdf = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 50
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 7
    name, label = "pybullet_kuka_iiwa_fk.json", "pybullet_data/kuka_iiwa/model.urdf (pybullet 3.2.7)"
else:
    urdf = os.path.join(here, "..", "..", "..", "..", "assets", "iiwa14.urdf")
    count, seed = 30, 3
    name, label = "pybullet_iiwa14_fk.json", "assets/iiwa14.urdf"
p.connect(p.DIRECT)
robot = p.loadURDF(urdf, useFixedBase=True)
movable = [j for j in range(p.getNumJoints(robot)) if p.getJointInfo(robot, j)[2] != p.JOINT_FIXED]
limits = [p.getJointInfo(robot, j)[8:10] for j in movable]
rng = random.Random(seed)
out = {"urdf": label, "generated_by": "gen_pybullet_fk.py %s(pybullet 3.2.7)" % ("--kuka %d %d " % (count, seed) if kuka else ""), "configs": []}
if kuka:
    out["joint_limits"] = limits
for _ in range(count):
    q = [rng.uniform(lo, hi) for lo, hi in limits]
    for j, v in zip(movable, q):
        p.resetJointState(robot, j, v)
    links = {}
    for j in range(p.getNumJoints(robot)):
        s = p.getLinkState(robot, j, computeForwardKinematics=True)
        links[p.getJointInfo(robot, j)[12].decode()] = {"position": list(s[4]), "quaternion_xyzw": list(s[5])}
    out["configs"].append({"q": q, "links": links})
json.dump(out, open(os.path.join(here, name), "w"))
print(name, sorted(links))
