#!/usr/bin/env python3
"""Writes the bundled example forays (JSON lines for `xmap record --nodes`).

Deterministic: the same files on every run. Descriptors are random bytes standing in for ORB
features; the localiser issue replaces these toy forays with rendered camera frames.
"""
import base64
import json
import math
import random
import uuid

rng = random.Random(20261213)


def node_id():
    return str(uuid.UUID(bytes=bytes(rng.getrandbits(8) for _ in range(16)), version=4))


def foray(agent, product, n, start_t, link_to=None, step=1.5):
    lines, prev = [], link_to
    for i in range(n):
        nid = node_id()
        desc = bytes(rng.getrandbits(8) for _ in range(32 * 24))
        node = {
            "id": nid,
            "agent": agent,
            "t": start_t + i * 0.5,
            "product": product,
            "quality": {"vo_inliers": rng.randint(80, 400)},
            "descriptors": {"kind": "orb", "bytes": 32, "data": base64.b64encode(desc).decode()},
            "keypoints": [[round(rng.uniform(0, 640), 2), round(rng.uniform(0, 480), 2)] for _ in range(24)],
        }
        if prev:
            yaw = rng.uniform(-0.05, 0.05)
            node["edges"] = [{
                "to": prev,
                "kind": "odometry",
                "translation": [round(-step + rng.uniform(-0.05, 0.05), 4), round(rng.uniform(-0.02, 0.02), 4), 0],
                "rotation": [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)],
            }]
        lines.append(node)
        prev = nid
    return lines


def write(name, lines):
    with open(name, "w") as f:
        for line in lines:
            f.write(json.dumps(line, separators=(",", ":")) + "\n")


f1 = foray("robot1", "BROAD", 12, 1000.0)
write("robot1-foray1.jsonl", f1)
write("robot2-foray1.jsonl", foray("robot2", "ORI", 10, 2000.0, link_to=f1[-1]["id"]))
f2 = foray("robot1", "BROAD", 8, 3000.0, link_to=f1[5]["id"])
write("robot1-foray2.jsonl", f2 + [{"delete": f1[0]["id"]}])
