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
and neither ends at its search bound; its correction is the mean of the two maps. Then, as a
check of that rule, each criterion frees an affine map from its own similarity (coordinate
descent of three corners) and the comment gives how far the two affine maps end apart.

Needs opencv-python-headless (a comparison tool, not a dependency of irfuse).
Usage: python3 scripts/msrs-truth-mind.py [../shared/data/ivf [scene ...]]
       python3 scripts/msrs-truth-mind.py DIR_WITH_ir_AND_vi   (the further TNO scenes of
       scripts/tno-more-pairs.py: DIR/{ir,vi}/NAME.png, scene ids tno-more/NAME)
"""
import os
import sys

import cv2
import numpy as np

from nmi_criteria import corners_apart, grad_mag, mind, nmi, quantise, similarity

ROOT = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/ivf"
PAIRS = [("msrs", n) for n in ["00537D", "00556D", "00633D", "00858N", "00881N", "01023N"]]
PAIRS.append(("m3fd", "M3FD_00471"))
# The layout of scripts/tno-more-pairs.py: ROOT/ir/NAME.png and ROOT/vi/NAME.png.
FLAT = os.path.isdir(os.path.join(ROOT, "ir"))
if FLAT:
    PAIRS = [("tno-more", n[:-4]) for n in sorted(os.listdir(os.path.join(ROOT, "ir"))) if n.endswith(".png")]
if len(sys.argv) > 2:  # only the scenes named (e.g. msrs/00633D)
    PAIRS = [p for p in PAIRS if f"{p[0]}/{p[1]}" in sys.argv[2:]]
TOL = 1.5
SCALES_HALF = np.arange(0.955, 1.0251, 0.005)
RADIUS_HALF = 8
# How far the affine stage may move a corner from the criterion's similarity (visible px).
AFFINE_BOUND = 12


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
        return self.score_map(similarity(s, tx, ty, self.c))

    def score_map(self, m):
        """The score of any 2x3 map (infrared px -> visible px)."""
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


def affine_of(sim, size):
    """The 2x3 matrix of a similarity (scale about the centre, x, y)."""
    w, h = size
    return similarity(sim[0], sim[1], sim[2], ((w - 1) / 2, (h - 1) / 2))


def three(size):
    w, h = size
    return np.float32([[0, 0], [w - 1, 0], [0, h - 1]])


def refine_affine(kind, ir, vi, sim):
    """Coordinate descent of an affine map, started at the criterion's similarity: the
    images of three frame corners move by 2, 1, 0.5, 0.25 visible px steps while the score
    rises. Returns the 2x3 map and whether a corner moved AFFINE_BOUND px or more."""
    crit = Criterion(kind, ir, vi)
    size = crit.size
    src = three(size)
    m0 = affine_of(sim, size)
    dst0 = np.float32([m0 @ [x, y, 1] for x, y in src])
    dst = dst0.copy()

    def score(d):
        return crit.score_map(cv2.getAffineTransform(src, d))

    best = score(dst)
    for step in [2.0, 1.0, 0.5, 0.25]:
        for _ in range(8):
            moved = False
            for i in range(3):
                for j in range(2):
                    for sgn in (1, -1):
                        t = dst.copy()
                        t[i, j] += sgn * step
                        v = score(t)
                        if v > best:
                            best, dst, moved = v, t, True
                            break
            if not moved:
                break
    at_bound = float(np.abs(dst - dst0).max()) >= AFFINE_BOUND
    return cv2.getAffineTransform(src, dst).astype(np.float64), at_bound


def corners_of(m, size):
    w, h = size
    return np.array([m @ [x, y, 1] for x, y in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)]])


def apart_maps(a, b, size):
    """Mean distance of the four frame corners under two 2x3 maps (visible px)."""
    return float(np.linalg.norm(corners_of(a, size) - corners_of(b, size), axis=1).mean())


print("# scene verified h11 h12 h13 h21 h22 h23 h31 h32 h33   (B, C, B-C px, bounds)")
for src, name in PAIRS:
    if FLAT:
        ir = cv2.imread(f"{ROOT}/ir/{name}.png", cv2.IMREAD_GRAYSCALE)
        vi = cv2.imread(f"{ROOT}/vi/{name}.png", cv2.IMREAD_GRAYSCALE)
    else:
        ir = cv2.imread(f"{ROOT}/{src}/ir_{name}.png", cv2.IMREAD_GRAYSCALE)
        vi = cv2.imread(f"{ROOT}/{src}/vi_{name}.png", cv2.IMREAD_GRAYSCALE)
    if ir is None or vi is None:
        sys.exit(f"missing ir_{name}.png or vi_{name}.png in {ROOT}/{src}")
    size = (vi.shape[1], vi.shape[0])
    b, b_bound = correct("B", ir, vi)
    c, c_bound = correct("C", ir, vi)
    d_sim = corners_apart(b, c, size)
    sim_bound = b_bound or c_bound
    ok = d_sim <= TOL and not sim_bound
    sm, tx, ty = [(x + y) / 2 for x, y in zip(b, c)]
    sim_mean = affine_of((sm, tx, ty), size)
    h = list(sim_mean[0]) + list(sim_mean[1]) + [0, 0, 1]
    # The check of the check: a similarity cannot hold a rig's small rotation or shear, so each
    # criterion also frees an affine map from its own similarity; reported, and the evaluation
    # docs say what it means for the pairs the similarity rule verifies.
    ab, ab_bound = refine_affine("B", ir, vi, b)
    ac, ac_bound = refine_affine("C", ir, vi, c)
    d_aff = apart_maps(ab, ac, size)
    print(
        f"{src}/{name} {'yes' if ok else 'no'} " + " ".join(f"{x:.6g}" for x in h)
        + f"   # B s {b[0]:.4f} ({b[1]:+.1f},{b[2]:+.1f})  C s {c[0]:.4f} ({c[1]:+.1f},{c[2]:+.1f})"
        + f"  B-C {d_sim:.2f} px{'  at a bound' if sim_bound else ''}; affine B-C {d_aff:.2f} px,"
        + f" B {apart_maps(ab, sim_mean, size):.2f} and C {apart_maps(ac, sim_mean, size):.2f} px from the row"
        + f"{'  (affine at a bound)' if ab_bound or ac_bound else ''}",
        flush=True,
    )
