#!/usr/bin/env python3
"""Replays `pushgrasp bench sim --export FILE.json` in pybullet: the same table, the same robot
URDF holding the same posture, the same objects (shapes, masses, inertia) dropped at the same
ticks and poses, stepped at the same rate with the same solver iterations and friction
coefficients (everything else at pybullet's defaults), and times the steps alone, as `bench
sim` does. Prints the median steps per second over REPEAT runs and one JSON line.

Usage: V/bin/python scripts/pybullet-bench-sim.py FILE.json [REPEAT]
Needs pybullet 3.2.7 and numpy in a virtual environment:
    python3 -m venv V && V/bin/pip install pybullet==3.2.7 numpy
"""
import json
import math
import statistics
import sys
import time

import pybullet as p


def shape(c):
    if "box" in c:
        return p.createCollisionShape(p.GEOM_BOX, halfExtents=c["box"])
    if "cylinder" in c:
        r, hh = c["cylinder"]
        return p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=2 * hh)
    if "sphere" in c:
        return p.createCollisionShape(p.GEOM_SPHERE, radius=c["sphere"])
    hulls = c["convex"]
    if len(hulls) == 1:
        return p.createCollisionShape(p.GEOM_MESH, vertices=hulls[0])
    return p.createCollisionShapeArray(
        shapeTypes=[p.GEOM_MESH] * len(hulls), vertices=hulls)


def run(d):
    p.resetSimulation()
    p.setGravity(0, 0, d["gravity_z"])
    p.setTimeStep(d["dt_s"])
    p.setPhysicsEngineParameter(numSolverIterations=d["solver_iterations"])
    t = d["table"]
    table = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=t["half_extents"]),
                              -1, t["centre"])
    p.changeDynamics(table, -1, lateralFriction=d["friction"], restitution=d["restitution"])
    r = d["robot"]
    yaw = math.radians(r["base_yaw_deg"])
    robot = p.loadURDF(r["urdf"], r["base"], p.getQuaternionFromEuler([0, 0, yaw]),
                       useFixedBase=True)
    movable = [j for j in range(p.getNumJoints(robot))
               if p.getJointInfo(robot, j)[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
    arm = [j for j in movable if p.getJointInfo(robot, j)[2] == p.JOINT_REVOLUTE][:len(r["home"])]
    for j, q in zip(arm, r["home"]):
        p.resetJointState(robot, j, q)
    for j in movable:
        info = p.getJointInfo(robot, j)
        target = r["home"][arm.index(j)] if j in arm else info[9]  # fingers: open (upper limit)
        if j not in arm:
            p.resetJointState(robot, j, target)
        p.setJointMotorControl2(robot, j, p.POSITION_CONTROL, targetPosition=target,
                                force=info[10], positionGain=r["kp"], velocityGain=r["kd"])
    drops = sorted(d["drops"], key=lambda x: x["tick"])
    k = 0
    stepping = 0.0
    for tick in range(d["steps"]):
        while k < len(drops) and drops[k]["tick"] == tick:
            o = drops[k]
            b = p.createMultiBody(o["mass_kg"], shape(o["collision"]), -1, o["position"],
                                  o["orientation"], baseInertialFramePosition=o["com"],
                                  baseInertialFrameOrientation=o["principal"])
            p.changeDynamics(b, -1, localInertiaDiagonal=o["inertia"],
                             lateralFriction=d["friction"],
                             rollingFriction=d["rolling_friction"],
                             spinningFriction=d["spinning_friction"],
                             restitution=d["restitution"])
            k += 1
        t0 = time.perf_counter()
        p.stepSimulation()
        stepping += time.perf_counter() - t0
    left = sum(1 for i in range(p.getNumBodies())
               if p.getBasePositionAndOrientation(p.getBodyUniqueId(i))[0][2] > -0.5) - 2
    return d["steps"] / stepping, left


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    path = sys.argv[1]
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    with open(path) as f:
        d = json.load(f)
    if d.get("format") != "pushgrasp-bench-sim":
        sys.exit(f"{path}: not a `pushgrasp bench sim --export` file")
    p.connect(p.DIRECT)
    rates, left = [], 0
    for _ in range(repeat):
        rate, left = run(d)
        rates.append(rate)
    med = statistics.median(rates)
    print(f"pybullet {p.getAPIVersion()}: {len(d['drops'])} objects, {1 / d['dt_s']:.0f} Hz, "
          f"{d['steps']} steps, median of {repeat}: {med:.0f} steps/s ({left} objects above the floor)")
    print(json.dumps({"simulator": "pybullet", "objects": len(d["drops"]), "hz": 1 / d["dt_s"],
                      "steps": d["steps"], "repeat": repeat, "steps_per_s": med,
                      "all_steps_per_s": rates, "objects_left": left}))


if __name__ == "__main__":
    main()
