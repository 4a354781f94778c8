#!/usr/bin/env python3
"""Writes the bundled example forays (JSON lines for `xmap record --nodes`).

Deterministic: the same files on every run (python3 generate.py, in this directory).

A street is a row of places; a place is what a camera can see there: 96 ORB-like features,
each a random 32-byte descriptor with a 2D keypoint in the place's image. A node is one
robot's view of a place: a 64-feature window of the place's features, with a few descriptor
bits flipped and the keypoints moved by a small 2D similarity (the camera a little turned,
nearer or further) plus pixel noise. Two views of one place therefore pass the localiser that
Γ_M runs at a merge (libxmap/src/merge/matcher.cpp: mutual nearest neighbours, ratio test,
RANSAC over a 2D similarity); views of different places share nothing. The views have 2D
keypoints only, no landmarks, so the matcher verifies geometry but observes no relative pose
(the identity stands for it, xmap-merge(1)); that keeps the files small.

The forays, in the order two-robots.sh records them:
  robot1-foray1  robot1 along BROAD, places B0..B7 (B7 is the junction with ORI)
  robot2-foray1  robot2 (a clone of robot1's map) along ORI from the junction
  robot1-foray2  robot1 on along BROAD past the junction, places B8..B13; deletes its B0 node
  robot2-foray2  robot2 back at the junction, then along BROAD over B8..B11: the same places
                 as robot1's foray 2, so the trade matches those four pairs
Each view has quality.vo_inliers; at a match the view with more survives (choice inliers).
"""
import base64
import json
import math
import random
import uuid

rng = random.Random(20261213)

FEATURES = 96  # per place
WINDOW = 64    # features per view
WIDTH, HEIGHT = 640, 480


def node_id():
    return str(uuid.UUID(bytes=bytes(rng.getrandbits(8) for _ in range(16)), version=4))


def place():
    return {
        "descriptors": [bytes(rng.getrandbits(8) for _ in range(32)) for _ in range(FEATURES)],
        "keypoints": [(rng.uniform(40, WIDTH - 40), rng.uniform(40, HEIGHT - 40)) for _ in range(FEATURES)],
    }


def view(p, flips=4, noise=0.3):
    """A window of place p's features, as one camera frame sees them."""
    offset = rng.randint(0, FEATURES - WINDOW)
    angle, scale = rng.uniform(-0.06, 0.06), rng.uniform(0.95, 1.05)
    s = scale * complex(math.cos(angle), math.sin(angle))
    centre = complex(WIDTH / 2, HEIGHT / 2)
    t = complex(rng.uniform(-20, 20), rng.uniform(-15, 15))
    data, keypoints = bytearray(), []
    for i in range(offset, offset + WINDOW):
        d = bytearray(p["descriptors"][i])
        for _ in range(flips):
            b = rng.randrange(256)
            d[b // 8] ^= 1 << (b % 8)
        data += d
        k = s * (complex(*p["keypoints"][i]) - centre) + centre + t
        keypoints.append([round(k.real + rng.gauss(0, noise), 1), round(k.imag + rng.gauss(0, noise), 1)])
    return {
        "descriptors": {"kind": "orb", "bytes": 32, "data": base64.b64encode(bytes(data)).decode()},
        "keypoints": keypoints,
    }


def foray(agent, product, places, start_t, link_to=None, step=1.5):
    """One view per place, in driving order, chained by odometry edges."""
    lines, prev = [], link_to
    for i, p in enumerate(places):
        nid = node_id()
        node = {
            "id": nid,
            "agent": agent,
            "t": start_t + i * 0.5,
            "product": product,
            "quality": {"vo_inliers": rng.randint(80, 400)},
        }
        node.update(view(p))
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


broad = [place() for _ in range(14)]
ori = [place() for _ in range(6)]

f1 = foray("robot1", "BROAD", broad[:8], 1000.0)
write("robot1-foray1.jsonl", f1)
junction = f1[-1]["id"]
write("robot2-foray1.jsonl", foray("robot2", "ORI", ori, 2000.0, link_to=junction))
f2 = foray("robot1", "BROAD", broad[8:], 3000.0, link_to=junction)
write("robot1-foray2.jsonl", f2 + [{"delete": f1[0]["id"]}])
write("robot2-foray2.jsonl", foray("robot2", "BROAD", broad[8:12], 4000.0, link_to=junction))
