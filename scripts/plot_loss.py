#!/usr/bin/env python3
"""Loss curve of a training run: full-resolution L1 (train, smoothed) and validation EPE
(procedural validation pairs) against training minutes, as a PNG (Pillow only).

    scripts/.venv/bin/python scripts/plot_loss.py train/runs/tiny0/log.csv docs/img/loss_tiny0.png
"""
import csv
import sys

from PIL import Image, ImageDraw


def main(log_path, out_path):
    rows = list(csv.DictReader(open(log_path)))
    t = [float(r["elapsed_s"]) / 60 for r in rows]
    full = [float(r["l1.disp.full"]) for r in rows]
    smooth, acc = [], None
    for v in full:
        acc = v if acc is None else 0.98 * acc + 0.02 * v
        smooth.append(acc)
    val = [(float(r["elapsed_s"]) / 60, float(r["val_epe"])) for r in rows if r.get("val_epe")]
    W, H, L, B, T, R = 900, 420, 60, 40, 30, 20
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    tmax = max(t) if t else 1.0
    ymax = max(max(smooth[len(smooth) // 50:] or [1.0]), max((v for _, v in val), default=1.0)) * 1.1
    X = lambda m: L + (W - L - R) * m / tmax
    Y = lambda v: H - B - (H - B - T) * min(v, ymax) / ymax
    d.rectangle([L, T, W - R, H - B], outline="black")
    for k in range(0, int(ymax) + 1, max(1, int(ymax / 8))):
        d.line([L, Y(k), W - R, Y(k)], fill=(225, 225, 225))
        d.text((L - 30, Y(k) - 6), f"{k}", fill="black")
    for m in range(0, int(tmax) + 1, 10):
        d.text((X(m) - 6, H - B + 6), f"{m}", fill="black")
    d.line([(X(a), Y(b)) for a, b in zip(t, smooth)], fill=(40, 90, 200), width=2)
    if len(val) > 1:
        d.line([(X(a), Y(b)) for a, b in val], fill=(220, 60, 40), width=2)
    for a, b in val:
        d.ellipse([X(a) - 3, Y(b) - 3, X(a) + 3, Y(b) + 3], fill=(220, 60, 40))
    d.text((L + 10, T + 6), "blue: train full-res L1 px (smoothed)   red: validation EPE px (procedural pairs)", fill="black")
    d.text((W // 2 - 60, H - 18), "training minutes (2-core CPU)", fill="black")
    img.save(out_path)
    last = val[-1] if val else (0, float("nan"))
    print(f"{len(rows)} steps, {tmax:.1f} min; last val EPE {last[1]:.3f} px at {last[0]:.1f} min -> {out_path}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
