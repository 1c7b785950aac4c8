#!/usr/bin/env python3
"""Side-by-side picture of ours vs OpenCV SGBM on a few representative scenes.

    scripts/.venv/bin/python scripts/montage.py --pictures OURS_DIR \
        --sgbm-pictures docs/results/sgbm_pictures --data ../shared/data/stereo \
        --out docs/img/results_montage.png [--scenes a,b,c] [--tile-width 200]

One row per scene: left image, GT, ours, SGBM, our error, SGBM error.
OURS_DIR is a `host-sim eval --pictures` folder ({scene}_gt.png,
{scene}_disparity.png, {scene}_error.png); the SGBM folder is written by
scripts/sgbm_baseline.py --pictures ({scene}_sgbm.png, {scene}_sgbm_error.png).
Both use the colour ramps of host-sim/src/io/colormap.rs with the same scale (GT
maximum), so colours compare directly. Colour-mapped tiles are downscaled by
averaging only their non-black (valid) pixels, so sparse KITTI GT and error
points look denser than they are. Pillow only.
"""

import argparse
import os
import sys

from PIL import Image, ImageDraw, ImageFont

DEFAULT_SCENES = [
    "middlebury2001-tsukuba",
    "middlebury2003-cones",
    "middlebury2014-adirondack",
    "kitti2012-000000_10",
    "kitti2015-000000_10",
]
COLUMNS = [
    ("left image", "data", "{scene}/left.png"),
    ("ground truth", "ours", "{scene}_gt.png"),
    ("ours", "ours", "{scene}_disparity.png"),
    ("OpenCV SGBM", "sgbm", "{scene}_sgbm.png"),
    ("our error", "ours", "{scene}_error.png"),
    ("SGBM error", "sgbm", "{scene}_sgbm_error.png"),
]
# Error bands of host-sim/src/io/colormap.rs (ERR_BANDS), on n = min(e/3, e/(0.05 gt)).
ERR_BANDS = [
    ("1/16", (50, 55, 150)),
    ("1/8", (70, 115, 185)),
    ("1/4", (115, 175, 210)),
    ("1/2", (170, 215, 235)),
    ("1", (225, 245, 250)),
    ("2", (255, 235, 150)),
    ("4", (250, 175, 95)),
    ("8", (240, 110, 65)),
    ("16", (210, 45, 40)),
    (">16", (160, 0, 35)),
]
DISP_RAMP = [
    (40, 20, 70), (60, 80, 200), (40, 150, 240), (25, 205, 215), (45, 240, 150), (120, 250, 70),
    (190, 235, 50), (245, 190, 45), (250, 125, 25), (215, 55, 10), (125, 15, 5),
]
PAD = 4
BG = (255, 255, 255)
FG = (20, 20, 20)


def font(size):
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType
    except TypeError:
        return ImageFont.load_default()


def text_h(draw, f):
    box = draw.textbbox((0, 0), "Ag", font=f)
    return box[3] - box[1]


def tile(path, width, colour_mapped):
    """Downscale to `width`. Photos: Lanczos. Colour-mapped pictures: mean colour
    of the non-black (valid) pixels of each output pixel's footprint, so sparse
    KITTI GT/error dots and GT holes neither fade into the black nor spread."""
    im = Image.open(path).convert("RGB")
    h = max(1, round(im.height * width / im.width))
    if not colour_mapped:
        return im.resize((width, h), Image.LANCZOS)
    mask = im.convert("L").point(lambda v: 255 if v > 0 else 0)
    small = im.resize((width, h), Image.BOX)
    cover = mask.resize((width, h), Image.BOX)
    rgb, cov = small.tobytes(), cover.tobytes()
    px = bytearray(len(rgb))
    for i, m in enumerate(cov):
        if m:
            k = 255.0 / m
            for c in range(3):
                px[3 * i + c] = min(255, round(rgb[3 * i + c] * k))
    out = Image.frombytes("RGB", (width, h), bytes(px))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pictures", required=True, help="host-sim eval --pictures folder (ours)")
    ap.add_argument("--sgbm-pictures", required=True, help="sgbm_baseline.py --pictures folder")
    ap.add_argument("--data", required=True, help="shared/data/stereo (for the left images)")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--scenes", default=",".join(DEFAULT_SCENES), help="comma-separated scene dirs")
    ap.add_argument("--tile-width", type=int, default=200)
    ap.add_argument("--title", default="Ours vs OpenCV StereoSGBM on real scenes")
    a = ap.parse_args(argv)

    roots = {"data": a.data, "ours": a.pictures, "sgbm": a.sgbm_pictures}
    scenes = [s.strip() for s in a.scenes.split(",") if s.strip()]
    missing = []
    for sc in scenes:
        for _, root, pat in COLUMNS:
            p = os.path.join(roots[root], pat.format(scene=sc))
            if not os.path.isfile(p):
                missing.append(p)
    if missing:
        sys.exit("missing pictures:\n  " + "\n  ".join(missing))

    tw = a.tile_width
    f_head, f_row, f_small = font(15), font(13), font(11)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    hh, rh, sh = text_h(probe, f_head), text_h(probe, f_row), text_h(probe, f_small)

    rows = []
    for sc in scenes:
        tiles = [tile(os.path.join(roots[root], pat.format(scene=sc)), tw, root != "data") for _, root, pat in COLUMNS]
        rows.append((sc, tiles))

    ncol = len(COLUMNS)
    width = PAD + ncol * (tw + PAD)
    title_h = hh + 2 * PAD
    head_h = rh + 2 * PAD
    body_h = sum(rh + PAD + max(t.height for t in tiles) + PAD for _, tiles in rows)
    legend_h = 3 * (sh + PAD) + 14 + 2 * PAD
    canvas = Image.new("RGB", (width, title_h + head_h + body_h + legend_h), BG)
    d = ImageDraw.Draw(canvas)
    d.text((PAD, PAD), a.title, fill=FG, font=f_head)
    y = title_h
    for i, (name, _, _) in enumerate(COLUMNS):
        x = PAD + i * (tw + PAD)
        w = d.textlength(name, font=f_row)
        d.text((x + (tw - w) / 2, y + PAD), name, fill=FG, font=f_row)
    y += head_h
    for sc, tiles in rows:
        d.text((PAD, y), sc, fill=(90, 90, 90), font=f_row)
        y += rh + PAD
        for i, t in enumerate(tiles):
            canvas.paste(t, (PAD + i * (tw + PAD), y))
        y += max(t.height for t in tiles) + PAD

    # Legend: disparity ramp and error bands.
    y += PAD
    d.text((PAD, y), "disparity 0 .. GT max, one scale for GT, ours and SGBM; black = none", fill=FG, font=f_small)
    bar_w = 2 * tw
    for x in range(bar_w):
        t = x / (bar_w - 1) * (len(DISP_RAMP) - 1)
        j = min(int(t), len(DISP_RAMP) - 2)
        u = t - j
        c = tuple(round(a0 + (b0 - a0) * u) for a0, b0 in zip(DISP_RAMP[j], DISP_RAMP[j + 1]))
        d.line([(PAD + x, y + sh + PAD), (PAD + x, y + sh + PAD + 12)], fill=c)
    ex = PAD + bar_w + 6 * PAD
    d.text((ex, y), "error bands by n = min(e / 3 px, e / 5 % of GT), upper edges; n > 1 = D1 outlier; black = no GT", fill=FG, font=f_small)
    bw = (width - ex - PAD) // len(ERR_BANDS)
    for i, (lab, c) in enumerate(ERR_BANDS):
        bx = ex + i * bw
        d.rectangle([bx, y + sh + PAD, bx + bw - 2, y + sh + PAD + 12], fill=c, outline=(160, 160, 160))
        d.text((bx + 2, y + sh + PAD + 14), lab, fill=FG, font=f_small)

    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    canvas.save(a.out, optimize=True)
    print(f"wrote {a.out} ({canvas.width}x{canvas.height}, {len(rows)} scenes)")


if __name__ == "__main__":
    main()
