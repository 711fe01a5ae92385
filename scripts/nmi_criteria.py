"""The criteria the truth scripts share (scripts/msrs-rig-consensus.py,
scripts/msrs-truth-mind.py, scripts/flight-truth-check.py): gradient magnitudes, their
quantisation and NMI, MIND descriptors, and the similarity map (scale about the centre, x, y) and the corner distance of two of them. Nothing here comes from src/register/dense.

Needs opencv-python-headless (a comparison tool, not a dependency of irfuse).
"""
import cv2
import numpy as np

BINS = 32


def grad_mag(a, sigma=1.5):
    a = cv2.GaussianBlur(a.astype(np.float32), (0, 0), sigma)
    gx, gy = cv2.Sobel(a, cv2.CV_32F, 1, 0), cv2.Sobel(a, cv2.CV_32F, 0, 1)
    return np.sqrt(gx * gx + gy * gy)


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


def corners_apart(a, b, size):
    """Mean distance of the four frame corners under two similarities (scale, x, y)."""
    (w, h) = size
    c = ((w - 1) / 2, (h - 1) / 2)
    d = []
    for x, y in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)]:
        pa = np.array([a[0] * (x - c[0]) + c[0] + a[1], a[0] * (y - c[1]) + c[1] + a[2]])
        pb = np.array([b[0] * (x - c[0]) + c[0] + b[1], b[0] * (y - c[1]) + c[1] + b[2]])
        d.append(np.linalg.norm(pa - pb))
    return float(np.mean(d))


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
