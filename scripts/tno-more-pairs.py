#!/usr/bin/env python3
"""More TNO scenes for the held-out part of the cross-modal evaluation set.

The 25 TNO pairs in ../shared/data/ivf/tno are a pick from the TNO Image Fusion Dataset
(figshare 1008029, CC BY 4.0, "provided proper credit is given to the owner (TNO, Soesterberg,
The Netherlands)"). The whole dataset is in the public repository
shubhamsah0101/image-processing, folder TNO_Image_Fusion_Dataset/ (fetched, not bundled). This
script takes its infrared/visible pairs of equal size, drops every one that is, or shows the
same place as, one of the 25 (the rule below, fixed before any pair was verified or
registered), keeps one scene per place, and writes OUT/{ir,vi}/NAME.png for
`examples/tno_truth.rs` (the truth check) and `examples/xmodal_set.rs --more OUT`.

Dropped (docs/CROSSMODAL.md, "Held-out part widened"):
- a pair equal to one of the 25 (normalised cross-correlation of 64x48 thumbnails >= 0.99 on
  the infrared or on the visible frame): 19 of them, which is how the 25 were identified;
- a near view of one of the 25 (thumbnail NCC >= 0.8 on either frame), another frame of a
  recording one of the 25 comes from (FEL Nato camp = 19, FEL tree = 20, Athena meting012 =
  02/23), or the same place looked up on the frames (the Athena APC hillside = 09; the TRICLOBS
  street of Marne_01/02/09 and Movie_12 = 12/13/15/16, with its Marne_03..11 and Movie_* frames);
- pairs whose two frames differ in size (not registered pixel to pixel): Marne_15, Movie_24;
- pairs with no thermal frame (NIR/visible only): Balls, House, Veluwe, Vlasakkers, pancake_house.
Kept, one per place (the first by name that verifies; the truth check, docs/xmodal_truth.txt):
see KEEP. Two places had more than one pair: the TRICLOBS hut (Kaptein_1654, verified, kept;
Kaptein_19 dropped) and the building with barbed wire (Marne_24 and barbed_wire_1 not verified,
barbed_wire_2 verified and kept).

Usage: python3 scripts/tno-more-pairs.py TNO_DATASET_DIR OUT_DIR
(TNO_DATASET_DIR: the folder holding Athena_images/, DHV_images/, FEL_images/, Triclobs_images/, tank/.)
"""
import os
import sys

import numpy as np
from PIL import Image

# name -> (infrared file, visible file), relative to the dataset folder.
KEEP = {
    "athena_helicopter": ("Athena_images/helicopter/IR_helib_011.bmp", "Athena_images/helicopter/VIS_helib_011.bmp"),
    "dhv_bench": ("DHV_images/bench/IR_37rad.bmp", "DHV_images/bench/VIS_37dhvR.bmp"),
    "dhv_wall": ("DHV_images/wall/IR_163rad.bmp", "DHV_images/wall/VIS_163dhvR.BMP"),
    "dhv_fire": ("DHV_images/Fire_sequence/part_1/thermal/RAD10.bmp", "DHV_images/Fire_sequence/part_1/dhv/DHV10.bmp"),
    "fel_duine": ("FEL_images/Duine_sequence/thermal/7400i.bmp", "FEL_images/Duine_sequence/visual/7400v.bmp"),
    "triclobs_Bosnia": ("Triclobs_images/Bosnia/LWIR_B.bmp", "Triclobs_images/Bosnia/VIS_R.bmp"),
    "triclobs_Kaptein_1654": ("Triclobs_images/Kaptein_1654/Kaptein_1654_IR.bmp", "Triclobs_images/Kaptein_1654/Kaptein_1654_Vis.bmp"),
    "triclobs_barbed_wire_2": ("Triclobs_images/barbed_wire_2/c_LWIR-MarnehNew_24RGB_1110.tif", "Triclobs_images/barbed_wire_2/a_VIS-MarnehNew_24RGB_1110.tif"),
    "triclobs_jeep_in_smoke": ("Triclobs_images/jeep_in_smoke/LWIR_B.bmp", "Triclobs_images/jeep_in_smoke/VIS_R.bmp"),
    "triclobs_soldier_behind_smoke": ("Triclobs_images/soldier_behind_smoke/LWIR-MarnehNew_15RGB_603.tif", "Triclobs_images/soldier_behind_smoke/VIS-MarnehNew_15RGB_603.tif"),
    "tank": ("tank/LWIR.tif", "tank/Vis.tif"),
}


def gray(path):
    return np.asarray(Image.open(path).convert("L"), dtype=np.float32)


def thumb(a):
    t = np.asarray(Image.fromarray(a.astype(np.uint8)).resize((64, 48), Image.BILINEAR), dtype=np.float32)
    t -= t.mean()
    return t / (np.linalg.norm(t) + 1e-9)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, out = sys.argv[1], sys.argv[2]
    ours = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "ivf", "tno")
    known = []
    if os.path.isdir(ours):
        for n in sorted(os.listdir(os.path.join(ours, "ir"))):
            known.append((n[:-4], thumb(gray(os.path.join(ours, "ir", n))), thumb(gray(os.path.join(ours, "vi", n)))))
    for kind in ("ir", "vi"):
        os.makedirs(os.path.join(out, kind), exist_ok=True)
    for name, (ir_f, vi_f) in KEEP.items():
        ir, vi = gray(os.path.join(src, ir_f)), gray(os.path.join(src, vi_f))
        if ir.shape != vi.shape:
            sys.exit(f"{name}: infrared {ir.shape} and visible {vi.shape} differ in size")
        ti, tv = thumb(ir), thumb(vi)
        near = max(((max(float((ti * a).sum()), float((tv * b).sum())), k) for k, a, b in known), default=(0.0, "-"))
        # The drop rule, checked again here: a kept pair must not be a near view of the 25.
        if near[0] >= 0.8:
            sys.exit(f"{name}: thumbnail NCC {near[0]:.2f} with TNO {near[1]} (a near view)")
        for kind, a in (("ir", ir), ("vi", vi)):
            Image.fromarray(a.astype(np.uint8)).save(os.path.join(out, kind, f"{name}.png"))
        print(f"{name:32s} {ir.shape[1]}x{ir.shape[0]}  nearest of the 25: TNO {near[1]} (NCC {near[0]:.2f})")


if __name__ == "__main__":
    main()
