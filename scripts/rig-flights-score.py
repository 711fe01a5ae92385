#!/usr/bin/env python3
"""Scores rig flights (scripts/rig-flights.sh): per flight, the frames done within 3 thermal px
of the construction's truth, the wrong frames done (more than 6 px off; on a wrong-scene flight
every frame done is wrong), the pairs withdrawn without a model (carried + contradicted), the
model and its error, and whether the flight meets the target
(>= 95% within 3 px and no wrong frame done; a wrong-scene flight: nothing done); then the
pairs' own claims (before the rig pass) by path, with how many are more than 6 px off.

Usage: python3 scripts/rig-flights-score.py ROOT RUN NAME...   (ROOT/NAME/RUN/run.sqlite and
ROOT/NAME/RUN.json as the batch wrote them)
"""
import json
import os
import sqlite3
import sys

import numpy as np

W, H = 160, 120


def err(truth, h):
    """Mean distance of the thermal frame's corners, thermal px: h mapped back through truth."""
    c = np.array([[0, 0, 1], [W - 1, 0, 1], [W - 1, H - 1, 1], [0, H - 1, 1]], float).T
    b = np.array(h) @ c
    b = np.linalg.inv(truth) @ (b / b[2])
    return float(np.linalg.norm(b[:2] / b[2] - c[:2], axis=0).mean())


root, run = sys.argv[1], sys.argv[2]
meets = total = 0
own = {}
for n in sys.argv[3:]:
    d = f"{root}/{n}"
    truth = np.array(json.load(open(f"{d}/truth.json")))
    wrong_scene = os.path.exists(f"{d}/wrong_scene")
    db = sqlite3.connect(f"{d}/{run}/run.sqlite")
    within = wrong = done = 0
    for status, h in db.execute("SELECT status, h FROM pairs"):
        if status != "done":
            continue
        done += 1
        e = float("inf") if wrong_scene or not h else err(truth, json.loads(h))
        within += e <= 3
        wrong += e > 6
    has_rig = db.execute(
        "SELECT COUNT(*) FROM sqlite_master WHERE name = 'rig_pairs'"
    ).fetchone()[0]
    q = (
        "SELECT COALESCE(r.own_status, p.status), COALESCE(r.own_registration, p.registration), "
        "CASE WHEN r.pair_id IS NULL THEN p.h ELSE r.own_h END FROM pairs p "
        "LEFT JOIN rig_pairs r ON r.pair_id = p.id"
        if has_rig
        else "SELECT status, registration, h FROM pairs"
    )
    for status, reg, h in db.execute(q):
        if status != "done" or reg in (None, "prior", "rig", "failed"):
            continue
        e = float("inf") if wrong_scene else err(truth, json.loads(h))
        o = own.setdefault(reg, [0, 0, 0])
        o[0] += 1
        o[1] += e <= 3
        o[2] += e > 6
    rig = json.load(open(f"{d}/{run}.json"))["rig"]
    m = rig.get("model")
    me = f"{err(truth, m['homography']):.2f} px" if m and not wrong_scene else "-"
    ok = (done == 0) if wrong_scene else (within >= 19 and wrong == 0)
    meets += ok
    total += 1
    print(
        f"{n:9s} within 3 px {within:2d}  wrong done {wrong:2d}  done {done:2d}  "
        f"withdrawn {rig.get('withdrawn', 0):2d}+{rig.get('contradicted', 0):<2d} "
        f"model {rig['source']:9s} {me:9s} "
        f"{'meets' if ok else '-'}"
    )
print(f"{meets} of {total} flights meet the target")
for reg, (c, w3, w6) in sorted(own.items()):
    print(f"own claims {reg:15s} {c:4d}, within 3 px {w3:4d}, more than 6 px off {w6:3d}")
