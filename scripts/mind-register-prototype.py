#!/usr/bin/env python3
"""A diagnostic, not part of irfuse: would a MIND criterion register what the orientation
field rho misses? Dense registration on MIND descriptors (modality-independent neighbourhood
descriptors, Heinrich et al. 2012: 4 neighbour directions, patch sigma 1 px after a 0.7 px
pre-blur), sum of squared differences minimised by Levenberg-Marquardt, coarse to fine over
source long sides 64 / 128 / 256 with the visible frame resampled to the thermal frame's
density, a similarity at the coarse levels and a homography at the finest (the dense path's
ladder), the same 9 starts (starts.rs) and the same 18 null alignments (confidence.rs):
confidence = (score - mean null) / std null, margin = score - best null, score = -SSD.

Nothing here comes from src/register/dense; it reads the evaluation set that
`xmodal_set` writes and prints one line per pair: the error in thermal px (mean corner
distance from the truth), confidence and margin. docs/CROSSMODAL.md, "A MIND criterion".

Needs opencv-python-headless and numpy (comparison tools, not dependencies of irfuse).
Usage: python3 scripts/mind-register-prototype.py SET_DIR TRUTH.json [hint|prior] [SUBSET]
"""
import json, sys, math, time
import cv2
import numpy as np

ROOT = sys.argv[1]
TRUTH = sys.argv[2]
MODE = sys.argv[3] if len(sys.argv) > 3 else "hint"
ONLY = sys.argv[4] if len(sys.argv) > 4 else None
SIGMA_PATCH = 1.0
PRESMOOTH = 0.7


def mind(a):
    # Not scripts/nmi_criteria.mind (the truth checks' criterion C): this one adds the two
    # diagonal neighbours and a pre-blur and replicates the border instead of wrapping it, so
    # that its gradients are usable by Levenberg-Marquardt.
    a = cv2.GaussianBlur(a, (0, 0), PRESMOOTH)
    d = []
    for dx, dy in [(1, 0), (0, 1), (1, 1), (1, -1)]:
        M = np.float32([[1, 0, dx], [0, 1, dy]])
        sh = cv2.warpAffine(a, M, (a.shape[1], a.shape[0]), borderMode=cv2.BORDER_REPLICATE)
        d.append(cv2.GaussianBlur((a - sh) ** 2, (0, 0), SIGMA_PATCH))
    d = np.stack(d, -1)
    v = d.mean(-1, keepdims=True)
    v = np.maximum(v, 0.01 * v.mean() + 1e-6)
    m = np.exp(-d / v)
    return (m / m.max(-1, keepdims=True)).astype(np.float32)


def level_maps(f, g):
    # pixel-centre convention x_l = (x + 0.5) * f - 0.5
    S = np.array([[f, 0, 0.5 * f - 0.5], [0, f, 0.5 * f - 0.5], [0, 0, 1]])
    D = np.array([[g, 0, 0.5 * g - 0.5], [0, g, 0.5 * g - 0.5], [0, 0, 1]])
    return S, D


def basis(model):
    # directions of dH (in normalised src coords u = (x - cx)/L)
    if model == "sim":
        B = np.zeros((4, 8))
        B[0, [0, 4]] = 1  # scale
        B[1, 1], B[1, 3] = -1, 1  # rotation
        B[2, 2] = 1
        B[3, 5] = 1
        return B
    return np.eye(8)


class Level:
    def __init__(self, src, dst, f, g):
        self.S, self.D = level_maps(f, g)
        self.s = cv2.resize(src, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        self.d = cv2.resize(dst, None, fx=g, fy=g, interpolation=cv2.INTER_AREA)
        self.ms, self.md = mind(self.s), mind(self.d)
        self.gx = np.stack([cv2.Sobel(self.md[..., c], cv2.CV_32F, 1, 0, ksize=1) * 0.5 for c in range(4)], -1)
        self.gy = np.stack([cv2.Sobel(self.md[..., c], cv2.CV_32F, 0, 1, ksize=1) * 0.5 for c in range(4)], -1)
        h, w = self.s.shape
        b = 3
        ys, xs = np.mgrid[b:h - b, b:w - b]
        self.xs, self.ys = xs.ravel().astype(np.float64), ys.ravel().astype(np.float64)
        self.msv = self.ms[b:h - b, b:w - b].reshape(-1, 4)
        self.cx, self.cy, self.L = (w - 1) / 2, (h - 1) / 2, max(w, h)
        self.N = np.array([[1 / self.L, 0, -self.cx / self.L], [0, 1 / self.L, -self.cy / self.L], [0, 0, 1]])

    def to_level(self, H):
        return self.D @ H @ np.linalg.inv(self.S)

    def from_level(self, Hl):
        return np.linalg.inv(self.D) @ Hl @ self.S

    def sample(self, img, qx, qy):
        x0 = np.floor(qx).astype(np.int64); y0 = np.floor(qy).astype(np.int64)
        fx = (qx - x0).astype(np.float32)[:, None]; fy = (qy - y0).astype(np.float32)[:, None]
        im = img.reshape(img.shape[0], img.shape[1], -1)
        a = im[y0, x0]; b = im[y0, x0 + 1]; c = im[y0 + 1, x0]; d = im[y0 + 1, x0 + 1]
        return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy

    def project(self, Hl):
        X = np.stack([self.xs, self.ys, np.ones_like(self.xs)])
        q = Hl @ X
        return q[0] / q[2], q[1] / q[2], q[2]

    def valid(self, qx, qy):
        h, w = self.d.shape
        return (qx >= 1) & (qx <= w - 2) & (qy >= 1) & (qy <= h - 2)

    def cost(self, Hl):
        qx, qy, _ = self.project(Hl)
        v = self.valid(qx, qy)
        if v.sum() < 0.3 * len(qx):
            return np.inf, v.mean()
        md = self.sample(self.md, qx[v], qy[v])
        r = md - self.msv[v]
        return float((r * r).sum(1).mean()), v.mean()

    def refine(self, Hl, model, iters=20):
        B = basis(model)
        lam = 1e-3
        c0, _ = self.cost(Hl)
        for _ in range(iters):
            qx, qy, wz = self.project(Hl)
            v = self.valid(qx, qy)
            if v.sum() < 0.3 * len(qx):
                break
            qx, qy, wz = qx[v], qy[v], wz[v]
            md = self.sample(self.md, qx, qy)
            gx = self.sample(self.gx, qx, qy)
            gy = self.sample(self.gy, qx, qy)
            r = (md - self.msv[v])  # n x 4
            # dH applied in normalised src coords: H' = H N^-1 (I + dP) N
            u = (self.xs[v] - self.cx) / self.L
            w_ = (self.ys[v] - self.cy) / self.L
            # derivative of q wrt dP entries: q = Hl N^-1 (I+dP) (u,w,1)
            A = Hl @ np.linalg.inv(self.N)
            # point after dP: (u + p0 u + p1 w + p2, w + p3 u + p4 w + p5, 1 + p6 u + p7 w)
            # dq/dpoint via A: q = A z / (A z)_3, z = (u, w, 1)
            z = np.stack([u, w_, np.ones_like(u)])
            Az = A @ z
            den = Az[2]
            # dq_x/dz_j = (A0j - qx A2j)/den
            dqx = (A[0][:, None] - (Az[0] / den)[None] * A[2][:, None]) / den  # 3 x n
            dqy = (A[1][:, None] - (Az[1] / den)[None] * A[2][:, None]) / den
            dz = np.zeros((8, 3, len(u)))
            dz[0, 0], dz[1, 0], dz[2, 0] = u, w_, 1
            dz[3, 1], dz[4, 1], dz[5, 1] = u, w_, 1
            dz[6, 2], dz[7, 2] = u, w_
            Jx = np.einsum('jn,pjn->pn', dqx, dz)  # 8 x n
            Jy = np.einsum('jn,pjn->pn', dqy, dz)
            Jx, Jy = B @ Jx, B @ Jy
            # residual per channel c: J_c = gx_c Jx + gy_c Jy
            JtJ = np.zeros((len(B), len(B)))
            Jtr = np.zeros(len(B))
            for c in range(4):
                Jc = gx[:, c][None] * Jx + gy[:, c][None] * Jy
                JtJ += Jc @ Jc.T
                Jtr += Jc @ r[:, c]
            n = len(u)
            JtJ /= n
            Jtr /= n
            improved = False
            for _t in range(6):
                dp = -np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), Jtr)
                d8 = B.T @ dp
                P = np.eye(3) + np.array([[d8[0], d8[1], d8[2]], [d8[3], d8[4], d8[5]], [d8[6], d8[7], 0]])
                Hn = A @ P @ self.N
                Hn = Hn / Hn[2, 2]
                c1, _ = self.cost(Hn)
                if c1 < c0:
                    Hl, c0 = Hn, c1
                    lam = max(lam / 3, 1e-7)
                    improved = True
                    break
                lam *= 4
            if not improved:
                break
        return Hl, c0


def centred(src_shape, dst_shape, s):
    h, w = src_shape
    H_, W_ = dst_shape
    cs, cd = ((w - 1) / 2, (h - 1) / 2), ((W_ - 1) / 2, (H_ - 1) / 2)
    return np.array([[s, 0, cd[0] - s * cs[0]], [0, s, cd[1] - s * cs[1]], [0, 0, 1]])


def footprint(src_shape, H):
    h, w = src_shape
    c = np.array([(w - 1) / 2, (h - 1) / 2, 1])
    q = H @ c
    q = q[:2] / q[2]
    J = local_scale(H, c[:2])
    return q, J * max(w, h)


def local_scale(H, p):
    e = 0.5
    pts = np.array([[p[0] - e, p[1], 1], [p[0] + e, p[1], 1], [p[0], p[1] - e, 1], [p[0], p[1] + e, 1]]).T
    q = H @ pts
    q = q[:2] / q[2]
    a = np.linalg.norm(q[:, 1] - q[:, 0]) / (2 * e)
    b = np.linalg.norm(q[:, 3] - q[:, 2]) / (2 * e)
    return math.sqrt(a * b)


def T(tx, ty):
    return np.array([[1, 0, tx], [0, 1, ty], [0, 0, 1.0]])


def about(c, k, rot=0.0):
    ca, sa = k * math.cos(rot), k * math.sin(rot)
    return np.array([[ca, -sa, c[0] - (ca * c[0] - sa * c[1])], [sa, ca, c[1] - (sa * c[0] + ca * c[1])], [0, 0, 1]])


def starts(src_shape, H, spread=0.03, rot=2.0):
    c, L = footprint(src_shape, H)
    d = spread * L
    out = [H]
    for tx, ty in [(d, 0), (-d, 0), (0, d), (0, -d)]:
        out.append(T(tx, ty) @ H)
    for k in [1 + spread, 1 - spread]:
        out.append(about(c, k) @ H)
    for r in [rot, -rot]:
        out.append(about(c, 1.0, math.radians(r)) @ H)
    return out


def nulls(src_shape, H):
    c, L = footprint(src_shape, H)
    out = []
    for frac in [0.1, 0.2]:
        for k in range(8):
            a = k * math.pi / 4
            out.append(T(frac * L * math.cos(a), frac * L * math.sin(a)) @ H)
    for k in [0.85, 1.15]:
        out.append(about(c, k) @ H)
    return out


def corner_err(Ht, He, shape):
    h, w = shape
    C = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], float).T
    p = np.linalg.inv(Ht) @ (He @ C)
    return float(np.linalg.norm(p[:2] / p[2] - C[:2], axis=0).mean())


def register(src, dst, H0, s):
    sl = max(src.shape)
    sides = [64, 128, 256]
    cands = starts(src.shape, H0)
    for li, side in enumerate(sides):
        side = min(side, sl)
        f = side / sl
        g = f / s
        lv = Level(src, dst, f, g)
        model = "sim" if li < len(sides) - 1 else "hom"
        res = []
        for H in cands:
            Hl, c = lv.refine(lv.to_level(H), model)
            res.append((c, lv.from_level(Hl)))
        res.sort(key=lambda t: t[0])
        # distinct
        keep = []
        for c, H in res:
            if all(corner_err(H, K, src.shape) > 3.0 for _, K in keep):
                keep.append((c, H))
        cands = [H for _, H in keep[:3]]
        last = (lv, keep)
    lv, keep = last
    cbest, Hbest = keep[0]
    nc = []
    for N in nulls(src.shape, Hbest):
        c, ov = lv.cost(lv.to_level(N))
        if np.isfinite(c):
            nc.append(c)
    nc = np.array(nc)
    score = -cbest
    ns = -nc
    conf = (score - ns.mean()) / max(ns.std(), 1e-4)
    margin = score - ns.max()
    rel = margin / max(abs(ns.mean()), 1e-9)
    second = keep[1][0] if len(keep) > 1 else np.inf
    return Hbest, dict(cost=cbest, conf=conf, margin=margin, rel=rel, nullmean=-ns.mean(), second=second - cbest)


pairs = json.load(open(TRUTH))["pairs"]
for p in pairs:
    if ONLY and ONLY not in p["subset"]:
        continue
    src = cv2.imread(f"{ROOT}/{p['src']}", 0).astype(np.float32)
    dst = cv2.imread(f"{ROOT}/{p['dst']}", 0).astype(np.float32)
    s = p["scale_hint"]
    if MODE == "hint":
        H0 = centred(src.shape, dst.shape, s)
    else:
        H0 = np.array(p["prior"])
    t0 = time.time()
    H, info = register(src, dst, H0, s)
    err = corner_err(np.array(p["homography"]), H, src.shape)
    print(f"{MODE} {p['subset']:<22} {p['origin']:<36} err {err:7.2f} conf {info['conf']:6.2f} margin {info['margin']:.4f} rel {info['rel']:.3f} second {info['second']:.4f} cost {info['cost']:.4f} {time.time()-t0:.1f}s", flush=True)
