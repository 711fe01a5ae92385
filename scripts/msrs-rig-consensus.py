#!/usr/bin/env python3
"""Can one correction fit all six MSRS pairs? (docs/CROSSMODAL.md, "A truth for MSRS from the
rig".) The MSRS frames come from one camera: if their published registration were off by a
constant, one similarity (scale about the centre, x, y; infrared px -> visible px) would fit
every scene. Per scene it is searched by two criteria, A (NMI of detrended intensities) and B
(NMI of gradient magnitudes), at half resolution and then refined at full resolution; the
script prints each scene's result and B's corner distance from the median of B over scenes.

Needs opencv-python-headless (a comparison tool, not a dependency of irfuse).
Usage: python3 scripts/msrs-rig-consensus.py [../shared/data/ivf/msrs]
"""
import sys

import cv2
import numpy as np

from nmi_criteria import corners_apart, grad_mag, nmi, quantise, similarity

DIR = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/ivf/msrs"
NAMES = ["00537D", "00556D", "00633D", "00858N", "00881N", "01023N"]


def detrended(a):
    a = a.astype(np.float32)
    return a - cv2.GaussianBlur(a, (0, 0), 25)


def search(fi, fv, scales, radius, step, centre=(0.0, 0.0)):
    h, w = fv.shape
    c = ((w - 1) / 2, (h - 1) / 2)
    border = np.zeros((h, w), bool)
    b = max(4, w // 26)
    border[b : h - b, b : w - b] = True
    qv = quantise(fv, border)
    best = (-1.0, None)
    offsets = np.arange(-radius, radius + 1e-9, step)
    for s in scales:
        for dx in offsets:
            for dy in offsets:
                tx, ty = centre[0] + dx, centre[1] + dy
                m = similarity(s, tx, ty, c)
                warped = cv2.warpAffine(fi, m, (w, h), flags=cv2.INTER_LINEAR)
                inside = cv2.warpAffine(np.ones_like(fi), m, (w, h), flags=cv2.INTER_NEAREST) > 0.5
                mask = border & inside
                v = nmi(quantise(warped, mask), qv, mask)
                if v > best[0]:
                    best = (v, (s, tx, ty))
    return best


def correct(fi, fv):
    half = lambda a: cv2.resize(a, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    _, (s, tx, ty) = search(half(fi), half(fv), np.arange(0.965, 1.0151, 0.005), 7, 1.0)
    v, (s, tx, ty) = search(fi, fv, np.arange(s - 0.005, s + 0.0051, 0.0025), 2, 0.5, (2 * tx, 2 * ty))
    return s, tx, ty, v


results = {}
for n in NAMES:
    ir = cv2.imread(f"{DIR}/ir_{n}.png", cv2.IMREAD_GRAYSCALE)
    vi = cv2.imread(f"{DIR}/vi_{n}.png", cv2.IMREAD_GRAYSCALE)
    if ir is None or vi is None:
        sys.exit(f"missing ir_{n}.png or vi_{n}.png in {DIR}")
    a = correct(detrended(ir), detrended(vi))
    b = correct(grad_mag(ir), grad_mag(vi))
    results[n] = (a, b, (vi.shape[1], vi.shape[0]))
    print(f"{n}  A: scale {a[0]:.4f} shift ({a[1]:+.1f}, {a[2]:+.1f})  "
          f"B: scale {b[0]:.4f} shift ({b[1]:+.1f}, {b[2]:+.1f})  "
          f"A-B {corners_apart(a, b, results[n][2]):.2f} px", flush=True)
med = tuple(float(np.median([r[1][k] for r in results.values()])) for k in range(3))
print(f"median of B: scale {med[0]:.4f} shift ({med[1]:+.2f}, {med[2]:+.2f})")
for n, (_, b, size) in results.items():
    print(f"{n}  B from the median: {corners_apart(b, med, size):.2f} visible px (corner mean)")
