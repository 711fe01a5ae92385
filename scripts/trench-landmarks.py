#!/usr/bin/env python3
"""An independent check of the flights' truth on TNO 03's trench (docs/BATCH.md, "Truth of the
flights"): point landmarks instead of edges.

The trench's right wall carries a row of posts whose tops are dark spots in the infrared image
and bright spots in the visible one. This finds both (local extrema of a blurred image against
its surroundings), warps the visible image into infrared px through the pair's verified
correction (the one every flight frame is rendered through), pairs each infrared spot with the
nearest visible one within 6 px and prints their offsets: where the correction holds they are
~0. Then, for each flight frame named, it registers the frame with `irfuse register` (dense,
from the rig's hint, the flights' own options) and prints where the claim moves the spots in
the frame relative to the frame's truth G (G⁻¹·H_claim(p) − p, infrared px), beside the spots'
own offsets: a claim that agrees with the landmarks moves them by about the same.

Usage: python3 scripts/trench-landmarks.py IRFUSE FLIGHTS_FIRST FLIGHTS_SECOND [RIG:NAME:K ...]
  (FLIGHTS_*: `scripts/rig-flights.sh first|second OUT` folders; RIG first or second), e.g.
  ... first:03D:13 second:03L:14
Needs numpy and opencv-python-headless (comparison tooling, not a runtime dependency).
"""
import json
import os
import re
import subprocess
import sys
import tempfile

import cv2
import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
TNO = os.path.join(ROOT, "..", "shared", "data", "ivf", "tno")
WALL = (380, 150, 600, 470)  # x0, y0, x1, y1: the right wall, infrared px
HINT = {"first": "1.8", "second": "2.0"}


def correction(pair):
    """The pair's verified correction, infrared px -> visible px, as `TNO_TRUTH` in
    src/eval/crossmodal.rs holds it (the rows the flights are rendered through)."""
    text = open(os.path.join(ROOT, "src", "eval", "crossmodal.rs"), encoding="utf-8").read()
    m = re.search(r'\("%s", \[([^\]]*)\], true\)' % pair, text)
    if not m:
        sys.exit(f"no verified correction for TNO {pair} in src/eval/crossmodal.rs")
    return np.array([float(v) for v in m.group(1).split(",")]).reshape(3, 3)[:2]


def spots(img, dark):
    g = cv2.GaussianBlur(img, (0, 0), 1.5)
    if dark:
        g = -g
    d = g - cv2.GaussianBlur(g, (0, 0), 6)
    x0, y0, x1, y1 = WALL
    peak = (d == cv2.dilate(d, np.ones((7, 7), np.uint8))) & (
        d > np.percentile(d[y0:y1, x0:x1], 99.3)
    )
    out = []
    for y, x in zip(*np.where(peak)):
        if x0 + 2 <= x < x1 - 2 and y0 + 2 <= y < y1 - 2:
            w = d[y - 2 : y + 3, x - 2 : x + 3].clip(0)
            yy, xx = np.mgrid[-2:3, -2:3]
            out.append((x + (w * xx).sum() / w.sum(), y + (w * yy).sum() / w.sum()))
    return np.array(out)


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    irfuse, first, second = sys.argv[1:4]
    ir = cv2.imread(os.path.join(TNO, "ir", "03.png"), 0).astype(np.float32)
    vi = cv2.imread(os.path.join(TNO, "vi", "03.png"), 0).astype(np.float32)
    viw = cv2.warpAffine(vi, correction("03"), (ir.shape[1], ir.shape[0]), flags=cv2.WARP_INVERSE_MAP)
    a, b = spots(ir, True), spots(viw, False)
    pairs = []
    for p in a:
        d = np.hypot(b[:, 0] - p[0], b[:, 1] - p[1])
        if len(d) and d.min() < 6:
            q = b[d.argmin()]
            pairs.append((p[0], p[1], q[0] - p[0], q[1] - p[1]))
    pairs = np.array(pairs)
    print(f"{len(pairs)} post tops paired; visible - infrared offset, median "
          f"({np.median(pairs[:, 2]):.2f}, {np.median(pairs[:, 3]):.2f}) px")
    for x, y, dx, dy in pairs:
        print(f"  infrared ({x:.1f}, {y:.1f}): ({dx:+.2f}, {dy:+.2f})")
    irg = ir.astype(np.uint8)
    for spec in sys.argv[4:]:
        rig, name, k = spec.split(":")
        d = os.path.join(first if rig == "first" else second, name)
        t_path = os.path.join(d, "thermal", f"T_{int(k):05}.png")
        t = cv2.imread(t_path, 0)
        _, _, _, loc = cv2.minMaxLoc(-cv2.matchTemplate(irg, t, cv2.TM_SQDIFF))
        g = np.array(json.load(open(os.path.join(d, "truth.json"))))
        with tempfile.TemporaryDirectory() as tmp:
            rep = os.path.join(tmp, "r.json")
            subprocess.run(
                [irfuse, "register", t_path, os.path.join(d, "rgb", f"V_{int(k):05}.png"),
                 "--register", "dense", "--backend", "cpu", "--scale-hint", HINT[rig],
                 "--max-hint-move", "0.15", "--report", rep],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
            r = json.load(open(rep)) if os.path.exists(rep) else {}
        if r.get("registration") != "dense":
            print(f"{spec}: not claimed")
            continue
        m = np.linalg.inv(g) @ np.array(r["homography"])

        def moved(px, py):
            q = m @ np.array([px, py, 1.0])
            return q[:2] / q[2] - (px, py)

        th, tw = t.shape
        corners = np.mean([np.hypot(*moved(px, py)) for px, py in
                           [(0, 0), (tw - 1, 0), (0, th - 1), (tw - 1, th - 1)]])
        inside = [(x - loc[0], y - loc[1], dx, dy) for x, y, dx, dy in pairs
                  if loc[0] <= x < loc[0] + tw and loc[1] <= y < loc[1] + th]
        cells = "; ".join(
            "spots ({:+.1f}, {:+.1f}) claim ({:+.1f}, {:+.1f})".format(dx, dy, *moved(x, y))
            for x, y, dx, dy in inside)
        print(f"{spec}: window at {loc}, claim {corners:.1f} px from G at the corners; "
              f"{cells or 'no post top inside'}")


if __name__ == "__main__":
    main()
