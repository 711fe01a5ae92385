#!/usr/bin/env python3
"""Is a flight frame's "wrong" claim wrong, or is the construction's truth off there?

A rig flight (examples/rig_flights.rs) renders every RGB frame through the TNO pair's one
verified correction, so its truth G holds where that correction holds; over a 3-D scene a
160x120 crop may align elsewhere. Per frame, two criteria that share nothing with the dense
registration's orientation field -- B, NMI of gradient magnitudes, and C, MIND descriptors
(scripts/nmi_criteria.py) -- each take their best score over similarity corrections (scale
0.98-1.02, shifts of up to 6 thermal px) around G and around the pair's own claim, and say which
side scores higher. Both favouring the claim means G itself is in doubt for that frame; both
favouring G, a false success. docs/BATCH.md, "Truth of the flights".

Needs opencv-python-headless (a comparison tool, not a dependency of irfuse).
Usage: python3 scripts/flight-truth-check.py ROOT RUN NAME#SEQ ...   (e.g. /tmp/f run 03L#12)
"""
import json
import sqlite3
import sys

import cv2
import numpy as np

from nmi_criteria import grad_mag, mind, nmi, quantise

W, H = 160, 120
BORDER = 6


def corner_gap(a, b):
    """Mean distance of the thermal frame's corners under b, mapped back through a (thermal px)."""
    c = np.array([[0, 0, 1], [W - 1, 0, 1], [W - 1, H - 1, 1], [0, H - 1, 1]], float).T
    p = np.linalg.inv(a) @ (b @ c)
    return float(np.linalg.norm(p[:2] / p[2] - c[:2], axis=0).mean())


class Frame:
    def __init__(self, thermal, rgb):
        self.t, self.v = thermal, rgb
        self.gt, self.gv = grad_mag(thermal), grad_mag(rgb)
        self.mt, self.mv = mind(thermal), mind(rgb)

    def warp(self, a, h, nearest=False):
        flags = (cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
        return cv2.warpPerspective(a, h, (W, H), flags=flags)

    def scores(self, h):
        """(B, C) of the thermal frame against the RGB frame seen through h (thermal -> RGB)."""
        m = self.warp(np.ones_like(self.v), h, True) > 0
        m[:BORDER, :] = m[-BORDER:, :] = False
        m[:, :BORDER] = m[:, -BORDER:] = False
        b = nmi(quantise(self.gt, m), quantise(self.warp(self.gv, h), m), m)
        mv = np.stack([self.warp(self.mv[..., i], h) for i in range(4)], -1)
        return b, -float(np.abs(mv[m] - self.mt[m]).mean())

    def best_near(self, h0, radius=6):
        cx, cy = (W - 1) / 2, (H - 1) / 2
        best = [-np.inf, -np.inf]
        for s in np.arange(0.98, 1.0201, 0.01):
            for tx in np.arange(-radius, radius + 0.1, 1.0):
                for ty in np.arange(-radius, radius + 0.1, 1.0):
                    c = np.array([[s, 0, cx - s * cx + tx], [0, s, cy - s * cy + ty], [0, 0, 1]])
                    for k, v in enumerate(self.scores(h0 @ c)):
                        best[k] = max(best[k], v)
        return best


root, run = sys.argv[1], sys.argv[2]
for spec in sys.argv[3:]:
    name, seq = spec.split("#")
    d = f"{root}/{name}"
    g = np.array(json.load(open(f"{d}/truth.json")))
    t = cv2.imread(f"{d}/thermal/T_{int(seq):05d}.png", 0).astype(np.float32)
    v = cv2.imread(f"{d}/rgb/V_{int(seq):05d}.png", 0).astype(np.float32)
    db = sqlite3.connect(f"{d}/{run}/run.sqlite")
    row = db.execute(
        "SELECT COALESCE(r.own_h, p.h) FROM pairs p LEFT JOIN rig_pairs r ON r.pair_id = p.id "
        "WHERE p.seq = ?",
        (int(seq),),
    ).fetchone()
    if not row or not row[0]:
        print(f"{spec}: no claim")
        continue
    claim = np.array(json.loads(row[0]))
    f = Frame(t, v)
    (bg, cg), (bc, cc) = f.best_near(g), f.best_near(claim)
    side = lambda a, b: "claim" if b > a else "G"
    print(
        f"{spec:9s} claim {corner_gap(g, claim):5.1f} px from G | B near G {bg:.4f}, near the "
        f"claim {bc:.4f}: {side(bg, bc):5s} | C near G {cg:.4f}, near the claim {cc:.4f}: "
        f"{side(cg, cc)}"
    )
