#!/usr/bin/env python3
"""How far each fitted silhouette edge tilts off the true limb, from `plumb eval --dump DIR`.

For every edge of every dumped frame (one CSV per frame and camera, a row per point with its
`true_residual_px`, the point's distance from the true limb), the true residuals of the points
the fit kept (|residual_px| <= 1 px) are regressed on the row: the slope times half the edge's
length is how far the fitted line's ends lie off the true limb, in opposite directions. A
constant offset of an edge moves the axis little; a tilt turns it, so this is the part of the
extractor's bias that reaches the measurement, per edge, before the geometry mixes the edges of
two cameras (which makes the verticality's own error a noisy judge of an edge locator).

    plumb eval SCENES... --frames 3 --no-baseline --max-sigma-deg 0.05 --dump DIR
    tools/edge-tilts.py DIR

Prints, per scene, the RMS and the largest half-tilt over its edges, then over all of them.
"""

import collections
import csv
import glob
import math
import sys

import numpy as np


def main(root):
    tilts = collections.defaultdict(list)
    for path in sorted(glob.glob(f"{root}/*.csv")):
        scene = path.rsplit("/", 1)[1].rsplit("_f", 1)[0]
        points = collections.defaultdict(list)
        with open(path) as f:
            for row in csv.DictReader(f):
                truth, residual = float(row["true_residual_px"]), float(row["residual_px"])
                if math.isnan(truth) or abs(residual) > 1.0:
                    continue
                points[row["side"]].append((float(row["v"]), truth))
        for edge in points.values():
            if len(edge) < 20:
                continue
            v, truth = np.array(edge).T
            slope = np.polyfit(v, truth, 1)[0]
            tilts[scene].append(slope * (v.max() - v.min()) / 2)
    everything = []
    for scene, t in sorted(tilts.items()):
        t = np.array(t)
        everything.extend(t)
        print(f"{scene[:40]:40} edges {len(t):3}  rms half-tilt {np.sqrt((t ** 2).mean()):.3f} px  max {np.abs(t).max():.3f}")
    t = np.array(everything)
    if len(t):
        print(f"{'all':40} edges {len(t):3}  rms half-tilt {np.sqrt((t ** 2).mean()):.3f} px")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else ".")
