#!/usr/bin/env python3
"""What the 1/4-resolution output alone costs: the ground truth itself pushed through it.

    scripts/.venv/bin/python scripts/oracle_quarter_res.py --data ../shared/data/stereo [--out docs/results/oracle_quarter_res.txt]

Per scene, the ground truth (full resolution, padded to a multiple of 16 like the engine's
input) is reduced to the network's 1/4 grid by the median of each 4x4 block's valid pixels
(blocks without one take the nearest valid block to their left), then brought back to full
resolution by bilinear up-sampling (what `host-sim eval --stages` does with every 1/4 stage
output) and by nearest-neighbour (a piecewise-constant 4x4 tile, the DEM's expansion with
zero slants). The metrics are those of `host-sim eval` (every valid GT pixel): a 1/4-grid
network that were exact at its own resolution could do no better than this, so the figure
bounds what the resolution alone costs. Evaluation only: nothing here trains or tunes.
"""
import argparse
import os
import sys
import warnings

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sgbm_baseline import load_gt, read_scenes  # noqa: E402


def quarter(gt):
    h, w = gt.shape
    H, W = (h + 15) // 16 * 16, (w + 15) // 16 * 16
    g = np.full((H, W), np.nan, np.float32)
    g[:h, :w] = gt
    blk = g.reshape(H // 4, 4, W // 4, 4).transpose(0, 2, 1, 3).reshape(H // 4, W // 4, 16)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks, filled below
        q = np.nanmedian(blk, axis=2)
    hole = np.isnan(q)
    if hole.any():
        idx = np.where(~hole, np.arange(q.shape[1])[None, :], 0)
        np.maximum.accumulate(idx, axis=1, out=idx)
        q = q[np.arange(q.shape[0])[:, None], idx]
        q[np.isnan(q)] = 0.0
    return q, (H, W)


def metrics(pred, gt):
    v = np.isfinite(gt)
    e = np.abs(pred[v] - gt[v])
    return 100.0 * (e > 2).mean(), 100.0 * ((e > 3) & (e > 0.05 * gt[v])).mean(), float(e.mean())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out")
    a = ap.parse_args()
    lines = ["scene                              bilinear: bad-2 %   D1 %  EPE px | nearest: bad-2 %   D1 %  EPE px"]
    rows = []
    for s in read_scenes(a.data):
        gt = load_gt(a.data, s)
        h, w = gt.shape
        q, (H, W) = quarter(gt)
        r = [metrics(cv2.resize(q, (W, H), interpolation=m)[:h, :w], gt) for m in (cv2.INTER_LINEAR, cv2.INTER_NEAREST)]
        rows.append(r)
        lines.append(f"{s['dir']:32s} {r[0][0]:14.2f} {r[0][1]:6.2f} {r[0][2]:7.3f} | {r[1][0]:14.2f} {r[1][1]:6.2f} {r[1][2]:7.3f}")
    m = np.mean(np.array(rows), axis=0)
    lines.append(f"{'mean of ' + str(len(rows)) + ' scenes':32s} {m[0][0]:14.2f} {m[0][1]:6.2f} {m[0][2]:7.3f} | {m[1][0]:14.2f} {m[1][1]:6.2f} {m[1][2]:7.3f}")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
