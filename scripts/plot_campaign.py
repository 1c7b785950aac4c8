#!/usr/bin/env python3
"""The whole campaign of one or more resumable runs against training steps (a resume
continues the curve, so steps, not minutes, are the axis): the smoothed train full-res L1,
and at every validation the bad-2 of disp.full and of the 1/8 and 1/4 GRU outputs, plus the
uncertainty's AUSE/random. Pillow only.

    python scripts/plot_campaign.py docs/img/campaign_v2.png train/runs/v2/log.csv train/runs/v2-zero-unc/log.csv
"""
import csv
import os
import sys

from PIL import Image, ImageDraw

COLOURS = [(40, 90, 200), (220, 60, 40), (30, 150, 60), (150, 60, 170)]


def load(path):
    rows = list(csv.DictReader(open(path)))
    name = os.path.basename(os.path.dirname(path))
    step = [int(r["step"]) for r in rows]
    full, acc = [], None
    for r in rows:
        v = float(r["l1.disp.full"])
        acc = v if acc is None else 0.98 * acc + 0.02 * v
        full.append(acc)
    val = [r for r in rows if r.get("val_epe")]
    return name, step, full, val


def panel(d, box, title, series, xmax, ymax, ylabel_every):
    L, T, R, B = box
    X = lambda s: L + (R - L) * s / xmax
    Y = lambda v: B - (B - T) * min(v, ymax) / ymax
    d.rectangle([L, T, R, B], outline="black")
    k = 0.0
    while k <= ymax:
        d.line([L, Y(k), R, Y(k)], fill=(225, 225, 225))
        d.text((L - 34, Y(k) - 6), f"{k:g}", fill="black")
        k += ylabel_every
    tick = 5000 if xmax > 15000 else 1000
    for s in range(0, int(xmax) + 1, tick):
        d.text((X(s) - 10, B + 4), f"{s // 1000}k", fill="black")
    d.text((L + 6, T + 4), title, fill="black")
    for pts, colour, dashed in series:
        if len(pts) > 1:
            xy = [(X(a), Y(b)) for a, b in pts]
            if dashed:
                for i in range(0, len(xy) - 1, 2):
                    d.line([xy[i], xy[i + 1]], fill=colour, width=2)
            else:
                d.line(xy, fill=colour, width=2)


def main(out, logs):
    runs = [load(p) for p in logs]
    xmax = max(max(s) for _, s, _, _ in runs) * 1.02
    W, H = 1000, 820
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    legend = "   ".join(f"{n}" for n, *_ in runs)
    d.text((60, 6), f"runs (colour order): {legend}", fill="black")
    for i, (n, *_r) in enumerate(runs):
        d.rectangle([60 + 8 * i, 20, 66 + 8 * i, 26], fill=COLOURS[i % 4])
    l1 = [(list(zip(s, f)), COLOURS[i % 4], False) for i, (_, s, f, _) in enumerate(runs)]
    ymax = max(max(f[len(f) // 20:]) for _, _, f, _ in runs) * 1.1
    panel(d, (60, 40, W - 20, 250), "train L1 of disp.full, px (smoothed)", l1, xmax, ymax, max(1.0, round(ymax / 6)))
    bad = []
    for i, (_, _, _, val) in enumerate(runs):
        c = COLOURS[i % 4]
        bad.append(([(int(r["step"]), float(r["val.disp.full"])) for r in val], c, False))
        bad.append(([(int(r["step"]), float(r["val.d8.iter2"])) for r in val if r.get("val.d8.iter2")], c, True))
    panel(d, (60, 280, W - 20, 560), "validation bad-2 %: disp.full (solid), d8.iter2 (dashed)", bad, xmax, 100.0, 10.0)
    au = [([(int(r["step"]), float(r["val_ause_rel"])) for r in val if r.get("val_ause_rel")], COLOURS[i % 4], False)
          for i, (_, _, _, val) in enumerate(runs)]
    panel(d, (60, 590, W - 20, 790), "validation AUSE / random of the uncertainty (1 = random)", au, xmax, 1.2, 0.2)
    d.text((W // 2 - 40, H - 16), "training steps", fill="black")
    img.save(out)
    for n, s, f, val in runs:
        last = val[-1] if val else {}
        print(f"{n}: {s[-1]} steps; last val bad-2 disp.full {last.get('val.disp.full', 'nan')} at step {last.get('step')}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
