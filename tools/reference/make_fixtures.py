#!/usr/bin/env python3
"""Reference fixtures for veer's kinematics and dynamics, computed by Pinocchio.

For each built-in robot this script

1. exports the model with `veer model urdf <robot>` into fixtures/<robot>.urdf,
2. loads that URDF into Pinocchio (PyPI `pin` 4.1),
3. draws random configurations (q within the joint limits, qd and qdd uniform), and
4. writes fixtures/<robot>.json with the inputs and, per arm, Pinocchio's end-effector
   position and rotation, world-aligned frame Jacobian, mass matrix H, Coriolis and
   centrifugal vector h, gravity vector g and inverse dynamics tau.

`cargo test` compares veer against these committed files, so CI needs no Python.

Usage: python3 tools/reference/make_fixtures.py [--veer PATH] [--count N] [--seed S]
"""

import argparse
import json
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

HERE = pathlib.Path(__file__).resolve().parent
ROBOTS = {"lab-arm": ["lab_ee"], "lwr": ["lwr_ee"], "dual-lwr": ["left_ee", "right_ee"]}


def chain_joints(model, frame_id):
    """Joint ids from the root to the frame's parent joint."""
    joints = []
    j = model.frames[frame_id].parentJoint
    while j != 0:
        joints.append(j)
        j = model.parents[j]
    return list(reversed(joints))


def limits_from_urdf(text):
    lim = {}
    for joint in ET.fromstring(text).iter("joint"):
        if joint.get("type") in ("revolute", "continuous"):
            el = joint.find("limit")
            lo, hi = float(el.get("lower", "-3.14")), float(el.get("upper", "3.14"))
            if joint.get("type") == "continuous" or lo >= hi:
                lo, hi = -np.pi, np.pi
            lim[joint.get("name")] = (lo, hi)
    return lim


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--veer", default=str(HERE.parents[1] / "target" / "release" / "veer"), help="veer binary")
    ap.add_argument("--count", type=int, default=25, help="configurations per robot")
    ap.add_argument("--seed", type=int, default=20261212)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out_dir = HERE / "fixtures"
    out_dir.mkdir(exist_ok=True)
    for robot, tools in ROBOTS.items():
        urdf = subprocess.run([args.veer, "model", "urdf", robot], check=True, capture_output=True, text=True).stdout
        (out_dir / f"{robot}.urdf").write_text(urdf)
        model = pin.buildModelFromXML(urdf)
        data = model.createData()
        limits = limits_from_urdf(urdf)
        arms = []
        for tool in tools:
            fid = model.getFrameId(tool)
            if fid >= model.nframes:
                sys.exit(f"{robot}: frame {tool} not found")
            jids = chain_joints(model, fid)
            arms.append({"frame": fid, "joints": jids, "names": [model.names[j] for j in jids],
                         "iv": [model.joints[j].idx_v for j in jids], "iq": [model.joints[j].idx_q for j in jids]})
        names = [n for a in arms for n in a["names"]]
        assert model.nq == model.nv == len(names), "every joint must be a 1-DOF revolute joint"
        cases = []
        for _ in range(args.count):
            qv = np.array([rng.uniform(*limits[n]) for n in names])
            qdv = rng.uniform(-2.0, 2.0, len(names))
            qddv = rng.uniform(-5.0, 5.0, len(names))
            q, v, a = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
            k = 0
            for arm in arms:
                for iq, iv in zip(arm["iq"], arm["iv"]):
                    q[iq], v[iv], a[iv] = qv[k], qdv[k], qddv[k]
                    k += 1
            pin.forwardKinematics(model, data, q, v, a)
            pin.updateFramePlacements(model, data)
            pin.computeJointJacobians(model, data, q)
            M = pin.crba(model, data, q)
            M = np.triu(M) + np.triu(M, 1).T
            g = pin.computeGeneralizedGravity(model, data, q).copy()
            h = pin.nonLinearEffects(model, data, q, v).copy() - g
            tau = pin.rnea(model, data, q, v, a).copy()
            per_arm = []
            for arm in arms:
                iv = arm["iv"]
                J = pin.getFrameJacobian(model, data, arm["frame"], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                oMf = data.oMf[arm["frame"]]
                per_arm.append({
                    "ee_pos": oMf.translation.tolist(),
                    "ee_rot": oMf.rotation.tolist(),
                    "J": J[:, iv].tolist(),
                    "H": M[np.ix_(iv, iv)].tolist(),
                    "h": h[iv].tolist(),
                    "g": g[iv].tolist(),
                    "tau": tau[iv].tolist(),
                })
            cases.append({"q": qv.tolist(), "qd": qdv.tolist(), "qdd": qddv.tolist(), "arms": per_arm})
        doc = {"robot": robot, "generator": f"pinocchio {pin.__version__}", "seed": args.seed,
               "joint_names": names, "cases": cases}
        (out_dir / f"{robot}.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(f"{robot}: {len(cases)} configurations, {len(names)} joints -> {out_dir / (robot + '.json')}")


if __name__ == "__main__":
    main()
