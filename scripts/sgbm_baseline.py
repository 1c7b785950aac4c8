#!/usr/bin/env python3
"""OpenCV StereoSGBM baseline on the real scenes in shared/data/stereo.

Reproduces the configuration of BASELINE-SGBM.md:

    StereoSGBM_create(minDisparity=0, numDisparities=ceil((gt_max+8)/16)*16,
                      blockSize=5, P1=8*3*25, P2=32*3*25, disp12MaxDiff=1,
                      uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                      mode=STEREO_SGBM_MODE_SGBM_3WAY)

on the BGR images as stored, output / 16, invalid (< 0) pixels filled row-wise
with the smaller of the nearest valid left and right neighbours. Metrics are
those of `host-sim eval` (host-sim/src/eval/metrics.rs): every pixel whose GT is
finite and > 0, no masks, at GT resolution; bad-x and D1 in percent.

The JSON has the schema of `host-sim eval --json` (model, precision, scenes,
mean); each scene additionally carries `ndisp` and `density` (fraction of
valid-GT pixels SGBM produced itself, before filling), as in BASELINE-SGBM.md.

With --pictures, writes `{scene}_sgbm.png` (disparity) and
`{scene}_sgbm_error.png` with numpy ports of `disparity_to_rgb` and
`error_to_rgb` from host-sim/src/io/colormap.rs, the disparity scaled to the GT
maximum exactly as `host-sim eval --pictures` does, so pictures compare 1:1.

Usage:
    scripts/.venv/bin/python scripts/sgbm_baseline.py --data ../shared/data/stereo \
        --json docs/results/sgbm.json [--pictures DIR] [--picture-max-width 400]
"""

import argparse
import csv
import json
import math
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

cv2.setNumThreads(1)

# --------------------------------------------------------------------------
# Colour ramps: a port of host-sim/src/io/colormap.rs (keep in sync).
# --------------------------------------------------------------------------

DISP_RAMP = np.array(
    [
        [40, 20, 70],
        [60, 80, 200],
        [40, 150, 240],
        [25, 205, 215],
        [45, 240, 150],
        [120, 250, 70],
        [190, 235, 50],
        [245, 190, 45],
        [250, 125, 25],
        [215, 55, 10],
        [125, 15, 5],
    ],
    dtype=np.float32,
)

ERR_EDGES = np.array([0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, np.inf], dtype=np.float32)
ERR_COLORS = np.array(
    [
        [50, 55, 150],
        [70, 115, 185],
        [115, 175, 210],
        [170, 215, 235],
        [225, 245, 250],
        [255, 235, 150],
        [250, 175, 95],
        [240, 110, 65],
        [210, 45, 40],
        [160, 0, 35],
    ],
    dtype=np.uint8,
)


def _round_half_away(x):
    """Rust's f32::round for x >= 0 (numpy's round is half-to-even)."""
    r = np.floor(x)
    return r + (x - r >= np.float32(0.5))


def ramp(table, t):
    """`ramp` of colormap.rs: piecewise-linear lookup, t clamped to [0, 1], f32 arithmetic."""
    t = np.asarray(t, dtype=np.float32)
    t = np.where(np.isnan(t), np.float32(0.0), np.clip(t, np.float32(0.0), np.float32(1.0)))
    n = table.shape[0]
    f = t * np.float32(n - 1)
    i = np.minimum(np.floor(f).astype(np.int64), n - 2)
    u = (f - i.astype(np.float32))[..., None]
    a, b = table[i], table[i + 1]
    v = _round_half_away(a + (b - a) * u)
    return np.clip(v, 0, 255).astype(np.uint8)


def colour_max(gt):
    """`colour_max(&p.disparity, Some(&gt))` of host-sim/src/cli/mod.rs: GT's largest finite value, at least 1."""
    fin = gt[np.isfinite(gt)]
    return max(float(fin.max()), 1.0) if fin.size else 1.0


def disparity_to_rgb(d, vmax):
    """`disparity_to_rgb`: d / vmax on the turbo-like ramp; non-finite pixels black."""
    d = np.asarray(d, dtype=np.float32)
    vmax = np.float32(vmax)
    if not (np.isfinite(vmax) and vmax > 0):
        fin = d[np.isfinite(d)]
        vmax = np.float32(fin.max()) if fin.size and fin.max() > 0 else np.float32(1.0)
    out = np.zeros(d.shape + (3,), np.uint8)
    ok = np.isfinite(d)
    out[ok] = ramp(DISP_RAMP, d[ok] / vmax)
    return out


def error_color(e, g):
    """`error_color`: band of n = min(e / 3, e / (0.05 g))."""
    e = np.asarray(e, dtype=np.float32)
    g = np.asarray(g, dtype=np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.fmin(e / np.float32(3.0), e / (np.float32(0.05) * g))
    idx = np.searchsorted(ERR_EDGES, n, side="left")  # first band with n <= edge
    return ERR_COLORS[np.minimum(idx, len(ERR_EDGES) - 1)]


def error_to_rgb(pred, gt):
    """`error_to_rgb`: bands where GT is finite and > 0, black elsewhere; a
    non-finite prediction scores as error = GT."""
    pred = np.asarray(pred, dtype=np.float32)
    gt = np.asarray(gt, dtype=np.float32)
    out = np.zeros(gt.shape + (3,), np.uint8)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(gt) & (gt > 0)
    p, g = pred[ok], gt[ok]
    e = np.where(np.isfinite(p), np.abs(p - g), g)
    out[ok] = error_color(e, g)
    return out


# --------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------


def read_scenes(data_dir):
    with open(os.path.join(data_dir, "scenes.csv"), newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("dir")]


def read_pfm(path):
    """`Pf`/`PF` PFM. Only the sign of the scale field is used (endianness);
    its magnitude is NOT applied (the MiddEval3 files carry -1/255 there).
    Rows are stored bottom-to-top."""
    with open(path, "rb") as f:
        raw = f.read()
    tokens, pos = [], 0
    while len(tokens) < 4:  # magic, width, height, scale; whitespace-separated
        while raw[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while not raw[pos : pos + 1].isspace():
            pos += 1
        tokens.append(raw[start:pos].decode("ascii"))
    pos += 1  # exactly one whitespace byte before the data
    magic, w, h, scale = tokens[0], int(tokens[1]), int(tokens[2]), float(tokens[3])
    ch = {"Pf": 1, "PF": 3}.get(magic)
    if ch is None:
        raise ValueError(f"{path}: not a PFM ({magic!r})")
    dt = np.dtype("<f4" if scale < 0 else ">f4")
    a = np.frombuffer(raw, dtype=dt, count=w * h * ch, offset=pos).reshape(h, w, ch)
    a = a[::-1, :, 0].astype(np.float32)
    return np.ascontiguousarray(a)


def load_gt(data_dir, s):
    path = os.path.join(data_dir, s["dir"], s["gt_file"])
    div = np.float32(float(s["gt_divisor"]))
    fmt = s["gt_format"]
    if fmt in ("png8", "png16"):
        v = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if v is None or v.ndim != 2:
            raise ValueError(f"{path}: expected a single-channel PNG")
        if (fmt == "png8") != (v.dtype == np.uint8):
            raise ValueError(f"{path}: {fmt} but dtype {v.dtype}")
        gt = v.astype(np.float32) / div
        gt[v == 0] = np.nan
    elif fmt == "pfm":
        gt = read_pfm(path)
        if div != 1:
            gt = gt / div
        gt[~np.isfinite(gt)] = np.nan
    else:
        raise ValueError(f"{s['dir']}: unknown gt_format {fmt!r}")
    return gt


# --------------------------------------------------------------------------
# SGBM
# --------------------------------------------------------------------------


def ndisp_for(gt_max):
    return int(math.ceil((gt_max + 8) / 16.0)) * 16


def make_sgbm(ndisp):
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=ndisp,
        blockSize=5,
        P1=8 * 3 * 25,
        P2=32 * 3 * 25,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )


def fill_invalid(d):
    """Row-wise hole filling: each invalid (< 0) pixel takes the smaller of the
    nearest valid value to its left and to its right (the one that exists if
    only one does; 0 if the row has none)."""
    h, w = d.shape
    valid = d >= 0
    cols = np.arange(w)[None, :].repeat(h, 0)
    # index of nearest valid to the left (inclusive), -1 if none
    li = np.where(valid, cols, -1)
    np.maximum.accumulate(li, axis=1, out=li)
    # index of nearest valid to the right (inclusive), w if none
    ri = np.where(valid, cols, w)
    ri = np.minimum.accumulate(ri[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None].repeat(w, 1)
    inf = np.float32(np.inf)
    lv = np.where(li >= 0, d[rows, np.clip(li, 0, w - 1)], inf)
    rv = np.where(ri < w, d[rows, np.clip(ri, 0, w - 1)], inf)
    fill = np.minimum(lv, rv)
    fill[~np.isfinite(fill)] = 0.0
    return np.where(valid, d, fill).astype(np.float32)


def evaluate(pred, gt):
    """host-sim/src/eval/metrics.rs `evaluate`: pixels with finite GT > 0; a
    non-finite prediction scores as error = GT."""
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(gt) & (gt > 0)
    g = gt[ok].astype(np.float64)
    p = pred[ok].astype(np.float64)
    e = np.where(np.isfinite(p), np.abs(p - g), g)
    n = int(g.size)
    if n == 0:
        return dict(epe=0.0, bad1=0.0, bad2=0.0, bad3=0.0, d1=0.0, valid_px=0)
    pct = lambda k: 100.0 * float(k) / n  # noqa: E731
    return dict(
        epe=float(e.sum() / n),
        bad1=pct((e > 1).sum()),
        bad2=pct((e > 2).sum()),
        bad3=pct((e > 3).sum()),
        d1=pct(((e > 3) & (e > 0.05 * g)).sum()),
        valid_px=n,
    )


def save_png(path, rgb, max_width=None):
    if max_width and rgb.shape[1] > max_width:
        h = max(1, round(rgb.shape[0] * max_width / rgb.shape[1]))
        # nearest neighbour keeps the exact ramp/band colours
        rgb = cv2.resize(rgb, (max_width, h), interpolation=cv2.INTER_NEAREST)
    if not cv2.imwrite(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"could not write {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="folder with scenes.csv (shared/data/stereo)")
    ap.add_argument("--json", required=True, help="output JSON (host-sim eval schema)")
    ap.add_argument("--pictures", help="folder for {scene}_sgbm.png and {scene}_sgbm_error.png")
    ap.add_argument("--picture-max-width", type=int, default=None,
                    help="downscale pictures wider than this (nearest neighbour); default: full size")
    ap.add_argument("--filter", help="only scenes whose dir contains this string")
    a = ap.parse_args(argv)

    scenes = read_scenes(a.data)
    if a.filter:
        scenes = [s for s in scenes if a.filter in s["dir"]]
    if not scenes:
        sys.exit(f"no scenes in {a.data}")
    if a.pictures:
        os.makedirs(a.pictures, exist_ok=True)

    results = []
    hdr = f"{'scene':<28} {'ndisp':>5} {'EPE px':>8} {'bad1%':>7} {'bad2%':>7} {'bad3%':>7} {'D1%':>7} {'density':>8} {'ms':>6}"
    print(f"opencv {cv2.__version__}, threads {cv2.getNumThreads()}")
    print(hdr)
    for s in scenes:
        sd = os.path.join(a.data, s["dir"])
        left = cv2.imread(os.path.join(sd, "left.png"), cv2.IMREAD_COLOR)
        right = cv2.imread(os.path.join(sd, "right.png"), cv2.IMREAD_COLOR)
        if left is None or right is None:
            sys.exit(f"{sd}: cannot read left.png/right.png")
        gt = load_gt(a.data, s)
        if gt.shape != left.shape[:2] or right.shape != left.shape:
            sys.exit(f"{sd}: size mismatch left {left.shape} right {right.shape} gt {gt.shape}")
        gt_max = float(np.nanmax(gt))
        ndisp = ndisp_for(gt_max)
        sgbm = make_sgbm(ndisp)
        t0 = time.perf_counter()
        raw = sgbm.compute(left, right).astype(np.float32) / np.float32(16.0)
        pred = fill_invalid(raw)
        ms = (time.perf_counter() - t0) * 1e3
        m = evaluate(pred, gt)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(gt) & (gt > 0)
        density = float((raw[ok] >= 0).mean()) if ok.any() else 0.0
        r = dict(scene=s["dir"], **m, ms=ms, ndisp=ndisp, density=density)
        results.append(r)
        print(f"{r['scene']:<28} {ndisp:>5} {r['epe']:>8.3f} {r['bad1']:>7.2f} {r['bad2']:>7.2f} "
              f"{r['bad3']:>7.2f} {r['d1']:>7.2f} {density:>8.3f} {ms:>6.0f}", flush=True)
        if a.pictures:
            vmax = colour_max(gt)
            save_png(os.path.join(a.pictures, f"{s['dir']}_sgbm.png"), disparity_to_rgb(pred, vmax), a.picture_max_width)
            save_png(os.path.join(a.pictures, f"{s['dir']}_sgbm_error.png"), error_to_rgb(pred, gt), a.picture_max_width)

    used = [r for r in results if r["valid_px"] > 0]
    mean = {k: float(np.mean([r[k] for r in used])) if used else 0.0 for k in ("epe", "bad1", "bad2", "bad3", "d1")}
    print(f"{'mean (' + str(len(used)) + ')':<28} {'':>5} {mean['epe']:>8.3f} {mean['bad1']:>7.2f} {mean['bad2']:>7.2f} "
          f"{mean['bad3']:>7.2f} {mean['d1']:>7.2f} {np.mean([r['density'] for r in used]):>8.3f} "
          f"{np.mean([r['ms'] for r in used]):>6.0f}")
    report = {
        "model": f"opencv-sgbm {cv2.__version__}",
        "precision": "sgbm",
        "scenes": results,
        "mean": mean,
    }
    d = os.path.dirname(a.json)
    if d:
        os.makedirs(d, exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(report, f, indent=2, sort_keys=True)
        f.write("\n")
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
