#!/usr/bin/env python3
"""Writes a TRUTH.json over the frames of rig flights (scripts/rig-flights.sh OUT), so that
`irfuse eval-register` scores every frame as a single pair: the flight-frame rows of
docs/CROSSMODAL.md (the pairs' own registrations, before any rig pass).

Each flight folder of OUT holding a truth.json gives 20 pairs thermal/T_i.png -> rgb/V_i.png
with the flight's one truth, the rig's scale hint, the truth as the prior (unused by the hint
mode) and the subset named after the flight; a wrong-scene flight's frames have no truth.

Usage: python3 scripts/flight-frames-truth.py OUT HINT PART > OUT/FRAMES.json
  (HINT 1.8 for the first rig, 2.0 for the second; PART tuning or heldout), then
  irfuse eval-register OUT/FRAMES.json --unit src --register dense --modes hint \
      --max-hint-move 0.15   (the flights' own bound, scripts/rig-flights.sh)
"""
import json
import os
import sys

root, hint, part = sys.argv[1], float(sys.argv[2]), sys.argv[3]
pairs = []
for name in sorted(os.listdir(root)):
    d = os.path.join(root, name)
    if not os.path.exists(os.path.join(d, "truth.json")):
        continue
    truth = json.load(open(os.path.join(d, "truth.json")))
    wrong = os.path.exists(os.path.join(d, "wrong_scene"))
    frames = sorted(f for f in os.listdir(os.path.join(d, "thermal")) if f.endswith(".png"))
    for f in frames:
        i = f[len("T_"):-len(".png")]
        pairs.append(
            {
                "src": f"{name}/thermal/{f}",
                "dst": f"{name}/rgb/V_{i}.png",
                "homography": truth,
                "scale_hint": hint,
                "prior": truth,
                "subset": "wrong-scene" if wrong else name,
                "part": part,
                "no_truth": wrong,
                "origin": f"{name}#{int(i)}",
            }
        )
json.dump({"pairs": pairs}, sys.stdout)
