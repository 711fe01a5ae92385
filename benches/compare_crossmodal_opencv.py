#!/usr/bin/env python3
"""Cross-modal comparison with OpenCV, and the TNO truth correction.

  python3 benches/compare_crossmodal_opencv.py DIR
      DIR holds NNN_thermal.png, NNN_visible.png and TRUTH.json as written by
      `cargo run --release --example crossmodal_eval -- --dump DIR` (the exact pairs the Rust
      test uses). Prints correct@1/3/5 thermal px, median error and false-success rate for
      ORB(1000) and ORB(5000) + BF Hamming + RANSAC, and for findTransformECC (homography, on
      gradient-magnitude images, started from the centred scaling by the true shrink factor:
      the same prior the Rust "hint" mode gets).

  python3 benches/compare_crossmodal_opencv.py --truth-check TNO_DIR
      A third opinion on the stored truth (`TNO_TRUTH` in src/eval_crossmodal.rs, found by NMI in
      examples/tno_truth.rs): findTransformECC (affine, gradient magnitudes sigma 2, a linear
      correlation rather than an information measure) started from the stored correction and
      from the published registration; prints the mean corner distance of each result from the
      stored correction (visible px, over the pair's frame). Comparison only: nothing uses it.

  python3 benches/compare_crossmodal_opencv.py --truth TNO_DIR
      (Superseded by examples/tno_truth.rs.) Re-estimates the registration of each TNO ir/vi pair (which is off by several pixels on
      most pairs) and prints the table pasted into src/eval_crossmodal.rs: an affine ir px -> vi
      px from findTransformECC on gradient magnitudes (sigma 2, started from the best integer
      shift by mutual information), kept as "verified" only when it converged and raises the
      normalised mutual information of the intensities (an independent criterion) above both
      the published registration and the best shift.
"""
import json
import sys
import time

import cv2
import numpy as np


def grad_mag(img, sigma=2.0):
    b = cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigma)
    gx = cv2.Sobel(b, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(b, cv2.CV_32F, 0, 1)
    return np.sqrt(gx * gx + gy * gy)


def nmi(a, b, mask, bins=32):
    h, _, _ = np.histogram2d(a[mask].ravel(), b[mask].ravel(), bins=bins, range=[[0, 256], [0, 256]])
    p = h / h.sum()
    px, py = p.sum(1), p.sum(0)
    ent = lambda q: -(q[q > 0] * np.log(q[q > 0])).sum()
    return (ent(px) + ent(py)) / ent(p)


def nmi_affine(ir, vi, a):
    """NMI of ir against vi sampled at a·x (a: 2x3, ir px -> vi px) over the valid region."""
    h, w = ir.shape
    warped = cv2.warpAffine(vi, a, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    ones = cv2.warpAffine(np.ones_like(vi) * 255, a, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
    mask = ones > 0
    mask[:16], mask[-16:], mask[:, :16], mask[:, -16:] = False, False, False, False
    return nmi(cv2.GaussianBlur(ir, (0, 0), 1.0), cv2.GaussianBlur(warped, (0, 0), 1.0), mask)


def truth_table(tno):
    rows = []
    for i in range(1, 26):
        n = "%02d" % i
        ir = cv2.imread(f"{tno}/ir/{n}.png", 0)
        vi = cv2.imread(f"{tno}/vi/{n}.png", 0)
        ident = np.float32([[1, 0, 0], [0, 1, 0]])
        # Best integer shift by NMI, +-15 px.
        best, bshift = -1, (0, 0)
        for dy in range(-15, 16, 1):
            for dx in range(-15, 16, 1):
                v = nmi_affine(ir, vi, np.float32([[1, 0, dx], [0, 1, dy]]))
                if v > best:
                    best, bshift = v, (dx, dy)
        # findTransformECC(template=ir, input=vi) finds w with vi(w·x) ~ ir(x): ir px -> vi px.
        start = np.float32([[1, 0, bshift[0]], [0, 1, bshift[1]]])
        ok, a = False, np.float32([[1, 0, bshift[0]], [0, 1, bshift[1]]])
        try:
            crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 300, 1e-7)
            cc, w = cv2.findTransformECC(grad_mag(ir), grad_mag(vi), start.copy(), cv2.MOTION_AFFINE, crit, None, 5)
            cand = w.astype(np.float32)
            v_c, v_0 = nmi_affine(ir, vi, cand), nmi_affine(ir, vi, ident)
            ok = cc > 0.15 and v_c > max(v_0, best)
            if ok:
                a = cand
        except cv2.error:
            pass
        rows.append((n, a, ok))
        print(f"// {n}: nmi shift {bshift} -> verified {ok}", file=sys.stderr, flush=True)
    for n, a, ok in rows:
        v = ", ".join("%.5f" % x for x in a.ravel())
        print(f'    ("{n}", [{v}], {"true" if ok else "false"}),')


def stored_truth():
    import os
    import re
    src = open(os.path.join(os.path.dirname(__file__), "..", "src", "eval_crossmodal.rs")).read()
    rows = re.findall(r'\("(\d\d)", \[([^\]]+)\], (true|false)\)', src)
    return {n: (np.array([float(x) for x in v.split(",")]).reshape(3, 3), ok == "true") for n, v, ok in rows}


def corner_distance(a, b, w, h):
    c = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], float).T
    pa, pb = a @ c, b @ c
    return float(np.linalg.norm(pa[:2] / pa[2] - pb[:2] / pb[2], axis=0).mean())


def truth_check(tno):
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 500, 1e-7)
    for n, (h, ok) in sorted(stored_truth().items()):
        ir = cv2.imread(f"{tno}/ir/{n}.png", 0)
        vi = cv2.imread(f"{tno}/vi/{n}.png", 0)
        hh, ww = ir.shape
        out = []
        for label, start in (("from stored", h[:2].astype(np.float32)), ("from published", np.eye(2, 3, dtype=np.float32))):
            try:
                # template = ir, input = vi: the warp maps ir px -> vi px, like the table.
                _, w = cv2.findTransformECC(grad_mag(ir), grad_mag(vi), start.copy(), cv2.MOTION_AFFINE, crit, None, 5)
                out.append(f"{label} {corner_distance(np.vstack([w, [0, 0, 1]]), h, ww, hh):6.2f}")
            except cv2.error:
                out.append(f"{label}  fails")
        print(f"{n} {'verified  ' if ok else 'unverified'} ECC vs stored (vi px): " + ", ".join(out), flush=True)


def corner_error_src(est, truth, w, h):
    c = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], float).T
    pe = est @ c
    pe = pe / pe[2]
    back = np.linalg.inv(truth) @ pe
    back = back / back[2]
    return float(np.linalg.norm(back[:2] - c[:2], axis=0).mean())


def summarise(name, errs, ok, ms):
    n = len(errs)
    good = [e for e, o in zip(errs, ok) if o]
    at = lambda t: sum(1 for e in good if e <= t) / n
    fs = sum(1 for e in good if e > 6.0) / n
    med = float(np.median(good)) if good else float("nan")
    print(f"{name:26} pairs {n} registered {len(good)} correct@1 {at(1):.2f} @3 {at(3):.2f} @5 {at(5):.2f} "
          f"median {med:.2f} false-success {fs:.3f} median ms {np.median(ms):.1f}")


def compare(d):
    truth = json.load(open(f"{d}/TRUTH.json"))["pairs"]
    for nfeat in (1000, 5000):
        orb = cv2.ORB_create(nfeatures=nfeat)
        bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
        errs, oks, ms = [], [], []
        for p in truth:
            s = cv2.imread(f"{d}/{p['src']}", 0)
            t = cv2.imread(f"{d}/{p['dst']}", 0)
            tru = np.array(p["homography"])
            t0 = time.time()
            k1, d1 = orb.detectAndCompute(s, None)
            k2, d2 = orb.detectAndCompute(t, None)
            h, ok = None, False
            if d1 is not None and d2 is not None and len(k1) >= 4 and len(k2) >= 4:
                m = bf.match(d1, d2)
                if len(m) >= 4:
                    a = np.float32([k1[x.queryIdx].pt for x in m])
                    b = np.float32([k2[x.trainIdx].pt for x in m])
                    h, inl = cv2.findHomography(a, b, cv2.RANSAC, 3.0 * float(np.sqrt(abs(np.linalg.det(tru[:2, :2])))))
                    # Same acceptance rule as irfuse's feature path: >= 15 inliers, >= 10% of matches.
                    ok = h is not None and inl is not None and inl.sum() >= 15 and inl.sum() >= 0.1 * len(m)
            ms.append((time.time() - t0) * 1e3)
            errs.append(corner_error_src(h, tru, s.shape[1], s.shape[0]) if h is not None else float("inf"))
            oks.append(bool(ok))
        summarise(f"ORB({nfeat})+BF+RANSAC", errs, oks, ms)
    errs, oks, ms = [], [], []
    for p in truth:
        s = cv2.imread(f"{d}/{p['src']}", 0)
        t = cv2.imread(f"{d}/{p['dst']}", 0)
        tru = np.array(p["homography"])
        f = float(np.sqrt(abs(np.linalg.det(tru[:2, :2]))))
        cs = np.array([(s.shape[1] - 1) / 2, (s.shape[0] - 1) / 2])
        cd = np.array([(t.shape[1] - 1) / 2, (t.shape[0] - 1) / 2])
        # ECC warps: input(W x) ~ template(x). Template = thermal (src), input = visible (dst):
        # W is then thermal px -> visible px, the same direction as the truth.
        w0 = np.array([[f, 0, cd[0] - f * cs[0]], [0, f, cd[1] - f * cs[1]], [0, 0, 1]], np.float32)
        t0 = time.time()
        ok, h = False, w0.astype(float)
        try:
            # ECC needs equal-size images: work on the visible image resampled to thermal density.
            crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-6)
            cc, w = cv2.findTransformECC(grad_mag(s, 1.0), grad_mag(t, f), w0, cv2.MOTION_HOMOGRAPHY, crit, None, 5)
            h, ok = w.astype(float), True
        except cv2.error:
            pass
        ms.append((time.time() - t0) * 1e3)
        errs.append(corner_error_src(h, tru, s.shape[1], s.shape[0]))
        oks.append(ok)
    summarise("findTransformECC(H, hint)", errs, oks, ms)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--truth-check":
        truth_check(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "--truth":
        truth_table(sys.argv[2])
    elif len(sys.argv) == 2:
        compare(sys.argv[1])
    else:
        print(__doc__)
        sys.exit(2)
