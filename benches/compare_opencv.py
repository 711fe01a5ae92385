#!/usr/bin/env python3
"""Side-by-side timing of irfuse (CPU reference) and OpenCV on the same frame pairs.

OpenCV path: ORB(1000) + BFMatcher(Hamming, crossCheck) + findHomography(RANSAC) + warpPerspective +
addWeighted. irfuse path: `irfuse bench` (same pairs, rebuilt from the same photos and seeds by
`irfuse bench --dump DIR`). Both exclude decoding. Prints medians and the ratio.

Usage: python3 benches/compare_opencv.py [--pairs 4] [--repeats 5] [--size 640x512:1920x1080]
Needs: pip install opencv-python-headless numpy (benchmark tooling only)."""
import argparse, json, os, statistics, subprocess, sys, tempfile, time
import cv2
import numpy as np

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ap = argparse.ArgumentParser()
ap.add_argument("--pairs", type=int, default=4)
ap.add_argument("--repeats", type=int, default=5)
ap.add_argument("--size", default="640x512:1920x1080")
ap.add_argument("--binary", default=os.path.join(root, "target/release/irfuse"))
args = ap.parse_args()

if not os.path.exists(args.binary):
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=root, check=True)

tmp = tempfile.mkdtemp()
res_json = os.path.join(tmp, "bench.json")
dump = os.path.join(tmp, "pairs")
subprocess.run([args.binary, "bench", "--backend", "cpu", "--size", args.size, "--pairs", str(args.pairs),
                "--repeats", str(args.repeats), "--json", res_json, "--dump", dump], check=True)
irf = json.load(open(res_json))[0]

cv2.setNumThreads(os.cpu_count())
times = {k: [] for k in ["detect_describe", "match", "homography", "warp_blend", "total"]}
registered = 0
for i in range(args.pairs):
    th = cv2.imread(os.path.join(dump, f"{i:03}_thermal.png"), cv2.IMREAD_GRAYSCALE)
    rgb = cv2.imread(os.path.join(dump, f"{i:03}_rgb.png"), cv2.IMREAD_COLOR)
    for r in range(args.repeats + 1):
        t0 = time.perf_counter()
        orb = cv2.ORB_create(1000)
        gray = cv2.cvtColor(rgb, cv2.COLOR_BGR2GRAY)
        k1, d1 = orb.detectAndCompute(th, None)
        k2, d2 = orb.detectAndCompute(gray, None)
        t1 = time.perf_counter()
        bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
        m = bf.match(d1, d2) if d1 is not None and d2 is not None else []
        t2 = time.perf_counter()
        H = None
        if len(m) >= 4:
            src = np.float32([k1[x.queryIdx].pt for x in m])
            dst = np.float32([k2[x.trainIdx].pt for x in m])
            H, mask = cv2.findHomography(src, dst, cv2.RANSAC, 5.0)
        t3 = time.perf_counter()
        if H is None:
            H = np.eye(3)
        warped = cv2.warpPerspective(th, H, (rgb.shape[1], rgb.shape[0]))
        warped = cv2.applyColorMap(warped, cv2.COLORMAP_INFERNO)
        out = cv2.addWeighted(warped, 0.5, rgb, 0.5, 0)
        t4 = time.perf_counter()
        if r == 0:
            registered += H is not None and len(m) >= 4
            continue
        for k, v in zip(times, [t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0]):
            times[k].append(1e3 * v)

med = {k: statistics.median(v) for k, v in times.items()}
print(f"\n{'stage (median ms)':<22}{'irfuse cpu':>12}{'OpenCV ' + cv2.__version__:>16}")
irf_dd = irf["median_ms"]["detect"] + irf["median_ms"]["describe"]
rows = [("detect+describe", irf_dd, med["detect_describe"]), ("match", irf["median_ms"]["match"], med["match"]),
        ("homography", irf["median_ms"]["homography"], med["homography"]), ("warp+blend", irf["median_ms"]["warp_blend"], med["warp_blend"]),
        ("total", irf["median_ms"]["total"], med["total"])]
for name, a, b in rows:
    print(f"{name:<22}{a:>12.2f}{b:>16.2f}")
print(f"\nirfuse / OpenCV total: {irf['median_ms']['total'] / med['total']:.2f}x  ({os.cpu_count()} cores, {args.pairs} pairs x {args.repeats} runs, {args.size})")
