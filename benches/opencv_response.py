#!/usr/bin/env python3
"""OpenCV's response recovery and merge on relight's test brackets, beside relight's.

    RELIGHT_BRACKETS_DIR=/tmp/brackets cargo test --release --test response write_the
    pip install numpy opencv-python-headless
    python3 benches/opencv_response.py /tmp/brackets

The brackets are tests/response.rs's: a step wedge bracketed at 8 shutter stops through a known
S-curve response with a knee (for the curve), and a sunny sky through the demo probe bracketed at
14 stops (for the merge). Prints, for relight and for OpenCV's CalibrateDebevec (its defaults:
70 samples, lambda 10) and CalibrateRobertson, the curve's largest error over codes 10-245, and
for each merge (relight's; OpenCV's MergeDebevec with each OpenCV curve) the error of the sky's
total energy and of the sun's (pixels above 100x the median), each merge scaled to the truth by
its median pixel ratio, as the test scales relight's.
"""
import sys
from pathlib import Path

import cv2
import numpy as np

d = Path(sys.argv[1])


def bracket(name):
    lines = [l.split() for l in (d / name / "exposures.txt").read_text().splitlines()
             if l.strip() and not l.startswith("#")]
    imgs = [cv2.imread(str(d / name / n), cv2.IMREAD_COLOR) for n, _ in lines]
    return imgs, np.array([float(t) for _, t in lines], dtype=np.float32)


def curve_csv(path):
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    return rows[:, 1:4] if rows.shape[1] == 4 else rows[:, 1:2].repeat(3, 1)


truth = curve_csv(d / "true-response.csv")[:, 0]


def curve_error(rgb):  # rgb: 256 x 3, any scale
    z = np.arange(10, 246)
    rel = rgb[z] / rgb[128] / (truth[z] / truth[128])[:, None]
    return float(np.abs(rel - 1).max())


wedge, wt = bracket("wedge")
sky, st = bracket("sky")
sky_truth = np.fromfile(d / "sky-truth.f32", dtype="<f4").reshape(512, 512, 3)
curves = {"relight (Debevec, every pixel)": curve_csv(d / "relight-response.csv")}
for name, cal in [("OpenCV CalibrateDebevec", cv2.createCalibrateDebevec()),
                  ("OpenCV CalibrateRobertson", cv2.createCalibrateRobertson())]:
    c = cal.process(wedge, wt).reshape(256, 3)[:, ::-1]  # BGR -> RGB
    curves[name] = c


def merge_errors(m):  # m: 512x512x3 RGB
    lit = sky_truth > 0
    scale = np.median(m[lit] / sky_truth[lit])
    m = m / scale
    sun = sky_truth > 100 * np.median(sky_truth[lit])
    total = m.sum() / sky_truth.sum() - 1
    sunerr = m[sun].sum() / sky_truth[sun].sum() - 1
    return total, sunerr


print("| method | curve: max error, codes 10-245 | merge: all the light | merge: the sun |")
print("|---|---|---|---|")
relight_merged = np.fromfile(d / "sky-relight.f32", dtype="<f4").reshape(512, 512, 3)
for name, c in curves.items():
    if name.startswith("relight"):
        total, sun = merge_errors(relight_merged)
        merge_name = "relight merge"
    else:
        bgr = c[:, ::-1].reshape(256, 1, 3).astype(np.float32)
        m = cv2.createMergeDebevec().process(sky, st, bgr)[:, :, ::-1]
        total, sun = merge_errors(m)
        merge_name = "MergeDebevec"
    print(f"| {name} | {100 * curve_error(c):.2f} % | {100 * total:+.2f} % ({merge_name}) "
          f"| {100 * sun:+.2f} % |")
