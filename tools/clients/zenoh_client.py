#!/usr/bin/env python3
"""A veer client in another language: lists the services' liveliness tokens and decodes
arm states (postcard) with PyPI eclipse-zenoh.

Usage: python3 tools/clients/zenoh_client.py --connect tcp/127.0.0.1:7447 [--cell lab]
           [--states 20] [--timeout 10]
Prints one JSON object: {"alive": [...], "states": [{"arm", "seq", "stamp_ns", "q_rad"}...]}.
"""

import argparse
import json
import struct
import sys
import threading
import time

import zenoh


def varint(buf, i):
    """Postcard unsigned varint (LEB128)."""
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7


def f64_seq(buf, i):
    n, i = varint(buf, i)
    vals = list(struct.unpack_from("<%dd" % n, buf, i))
    return vals, i + 8 * n


def decode_arm_state(buf):
    """The first fields of veer's ArmState (protocol/src/messages.rs): version, seq,
    stamp_ns, q_rad, qd_rad_s."""
    version, i = varint(buf, 0)
    seq, i = varint(buf, i)
    stamp, i = varint(buf, i)
    q, i = f64_seq(buf, i)
    qd, i = f64_seq(buf, i)
    return {"version": version, "seq": seq, "stamp_ns": stamp, "q_rad": q, "qd_rad_s": qd}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--cell", default="lab")
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--timeout", type=float, default=10.0)
    args = ap.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    prefix = f"veer/{args.cell}/health/"
    alive = set()
    deadline = time.time() + args.timeout
    while time.time() < deadline and len(alive) < 3:
        for reply in session.liveliness().get(prefix + "**", timeout=1.0):
            if reply.ok is not None:
                alive.add(str(reply.ok.key_expr)[len(prefix):])
        time.sleep(0.2)
    states = []
    done = threading.Event()

    def on_sample(sample):
        if len(states) >= args.states:
            done.set()
            return
        key = str(sample.key_expr)
        arm = key.split("/")[3]
        st = decode_arm_state(bytes(sample.payload.to_bytes()))
        st["arm"] = arm
        states.append(st)

    sub = session.declare_subscriber(f"veer/{args.cell}/arm/*/state", on_sample)
    done.wait(max(0.0, deadline - time.time()) + 2.0)
    sub.undeclare()
    session.close()
    print(json.dumps({"alive": sorted(alive), "states": states[: args.states]}))
    return 0 if states else 1


if __name__ == "__main__":
    sys.exit(main())
