#!/usr/bin/env python3
"""An independent check of the MSRS / M3FD registrations by a third criterion, C: the sum of
absolute differences of MIND descriptors (modality-independent neighbourhood descriptors,
Heinrich et al. 2012), next to criterion B (NMI of gradient magnitudes, as in
scripts/msrs-rig-consensus.py). docs/CROSSMODAL.md, "A truth for MSRS and M3FD".

MIND describes each pixel by how much its patch resembles the patches one pixel over in four
directions, normalised by the local variance of those distances: it is the same for any
monotone or non-monotone intensity mapping that keeps the local structure, so it suits LWIR
against visible. Neither criterion shares anything with src/register/dense (the orientation
field ρ) that the evaluation measures.

Per pair, each criterion searches a similarity (scale about the frame centre, x, y; infrared
px -> visible px) on a grid at half resolution, then a finer grid at full resolution. A pair
is verified when B and C end within TOL visible px (mean distance of the four frame corners)
and neither ends at its search bound; its correction is the mean of the two maps.

Needs opencv-python-headless (a comparison tool, not a dependency of irfuse).
Usage: python3 scripts/msrs-truth-mind.py [../shared/data/ivf]
"""
import sys

import cv2
import numpy as np

ROOT = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/ivf"
PAIRS = [("msrs", n) for n in ["00537D", "00556D", "00633D", "00858N", "00881N", "01023N"]]
PAIRS.append(("m3fd", "M3FD_00471"))
TOL = 1.5
BINS = 32
SCALES_HALF = np.arange(0.955, 1.0251, 0.005)
RADIUS_HALF = 8


def grad_mag(a, sigma=1.5):
    a = cv2.GaussianBlur(a.astype(np.float32), (0, 0), sigma)
    gx, gy = cv2.Sobel(a, cv2.CV_32F, 1, 0), cv2.Sobel(a, cv2.CV_32F, 0, 1)
    return np.sqrt(gx * gx + gy * gy)


def mind(a, patch_sigma=1.5):
    """Four MIND channels (one per neighbour direction), float32, values in (0, 1]."""
    a = a.astype(np.float32)
    d = []
    for dx, dy in [(1, 0), (-1, 0), (0, 1), (0, -1)]:
        shifted = np.roll(np.roll(a, dy, axis=0), dx, axis=1)
        d.append(cv2.GaussianBlur((a - shifted) ** 2, (0, 0), patch_sigma))
    d = np.stack(d, axis=-1)
    v = d.mean(axis=-1, keepdims=True)
    v = np.maximum(v, 1e-3 * v.mean() + 1e-6)
    m = np.exp(-d / v)
    return (m / m.max(axis=-1, keepdims=True)).astype(np.float32)


def quantise(a, mask):
    v = a[mask]
    lo, hi = np.percentile(v, 1), np.percentile(v, 99)
    return np.clip(((a - lo) / (hi - lo + 1e-6) * BINS).astype(np.int32), 0, BINS - 1)


def nmi(qa, qb, mask):
    joint = np.bincount((qa[mask] * BINS + qb[mask]).ravel(), minlength=BINS * BINS)
    p = joint.astype(np.float64) / joint.sum()
    pa, pb = p.reshape(BINS, BINS).sum(1), p.reshape(BINS, BINS).sum(0)

    def h(x):
        x = x[x > 0]
        return -(x * np.log(x)).sum()

    return (h(pa) + h(pb)) / h(p)


def similarity(s, tx, ty, c):
    return np.float64([[s, 0, c[0] - s * c[0] + tx], [0, s, c[1] - s * c[1] + ty]])


class Criterion:
    """score(map) -> higher is better, on one resolution of one pair."""

    def __init__(self, kind, ir, vi):
        self.kind = kind
        h, w = vi.shape[:2]
        self.size = (w, h)
        self.c = ((w - 1) / 2, (h - 1) / 2)
        self.interior = np.zeros((h, w), bool)
        b = max(4, w // 26)
        self.interior[b : h - b, b : w - b] = True
        if kind == "B":
            self.fi, self.fv = grad_mag(ir), grad_mag(vi)
            self.qv = quantise(self.fv, self.interior)
        else:
            self.fi, self.fv = mind(ir), mind(vi)
        self.ones = np.ones((h, w), np.float32)

    def score(self, s, tx, ty):
        m = similarity(s, tx, ty, self.c)
        warped = cv2.warpAffine(self.fi, m, self.size, flags=cv2.INTER_LINEAR)
        inside = cv2.warpAffine(self.ones, m, self.size, flags=cv2.INTER_NEAREST) > 0.5
        mask = self.interior & inside
        if self.kind == "B":
            return nmi(quantise(warped, mask), self.qv, mask)
        return -float(np.abs(warped[mask] - self.fv[mask]).mean())


def grid(crit, scales, radius, step, centre):
    best = (-np.inf, None)
    offsets = np.arange(-radius, radius + 1e-9, step)
    for s in scales:
        for dx in offsets:
            for dy in offsets:
                v = crit.score(s, centre[0] + dx, centre[1] + dy)
                if v > best[0]:
                    best = (v, (s, centre[0] + dx, centre[1] + dy))
    return best


def correct(kind, ir, vi):
    half = lambda a: cv2.resize(a, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    _, (s, tx, ty) = grid(Criterion(kind, half(ir), half(vi)), SCALES_HALF, RADIUS_HALF, 1.0, (0, 0))
    at_bound = (
        abs(s - SCALES_HALF[0]) < 1e-9
        or abs(s - SCALES_HALF[-1]) < 1e-9
        or max(abs(tx), abs(ty)) >= RADIUS_HALF - 1e-9
    )
    fine = Criterion(kind, ir, vi)
    v, (s, tx, ty) = grid(fine, np.arange(s - 0.005, s + 0.0051, 0.0025), 2, 0.5, (2 * tx, 2 * ty))
    return (s, tx, ty), at_bound


def corners(m, size):
    (w, h) = size
    c = ((w - 1) / 2, (h - 1) / 2)
    return np.array(
        [[m[0] * (x - c[0]) + c[0] + m[1], m[0] * (y - c[1]) + c[1] + m[2]]
         for x, y in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)]]
    )


def apart(a, b, size):
    return float(np.linalg.norm(corners(a, size) - corners(b, size), axis=1).mean())


print("# scene verified h11 h12 h13 h21 h22 h23 h31 h32 h33   (B, C, B-C px, bounds)")
for src, name in PAIRS:
    ir = cv2.imread(f"{ROOT}/{src}/ir_{name}.png", cv2.IMREAD_GRAYSCALE)
    vi = cv2.imread(f"{ROOT}/{src}/vi_{name}.png", cv2.IMREAD_GRAYSCALE)
    if ir is None or vi is None:
        sys.exit(f"missing ir_{name}.png or vi_{name}.png in {ROOT}/{src}")
    size = (vi.shape[1], vi.shape[0])
    b, b_bound = correct("B", ir, vi)
    c, c_bound = correct("C", ir, vi)
    d = apart(b, c, size)
    ok = d <= TOL and not b_bound and not c_bound
    s, tx, ty = [(x + y) / 2 for x, y in zip(b, c)]
    cx, cy = (size[0] - 1) / 2, (size[1] - 1) / 2
    h = [s, 0, cx - s * cx + tx, 0, s, cy - s * cy + ty, 0, 0, 1]
    print(
        f"{src}/{name} {'yes' if ok else 'no'} " + " ".join(f"{x:.6g}" for x in h)
        + f"   # B s {b[0]:.4f} ({b[1]:+.1f},{b[2]:+.1f})  C s {c[0]:.4f} ({c[1]:+.1f},{c[2]:+.1f})"
        + f"  B-C {d:.2f} px  published-to-mean {apart((1, 0, 0), (s, tx, ty), size):.2f} px"
        + f"{'  B at bound' if b_bound else ''}{'  C at bound' if c_bound else ''}",
        flush=True,
    )
