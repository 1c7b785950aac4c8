#!/usr/bin/env python3
"""Sparsification plot of `host-sim eval --json` reports (Pillow only).

For each report: the mean over its scenes of the sparsification curve (pixels removed by
predicted uncertainty, most uncertain first) and of the oracle (removed by true error),
each scene's curve divided by its own mean EPE so scenes of different difficulty weigh the
same; a random order is the constant 1. The legend gives the mean `ause_rel`.

    python3 scripts/plot_sparsification.py docs/results/eval_f32.json [docs/results/eval_int8.json ...] \
        --out docs/img/sparsification.png
"""
import argparse
import json

from PIL import Image, ImageDraw

COLOURS = [(40, 90, 200), (220, 60, 40), (30, 150, 70), (150, 60, 170)]
COLOUR_NAMES = ["blue", "red", "green", "purple"]


def mean_curves(report):
    curves, oracles, fr = [], [], None
    for s in report["scenes"]:
        sp = s.get("sparsification")
        if not sp or not sp.get("mean_epe"):
            continue
        m = sp["mean_epe"]
        fr = sp["fractions"]
        curves.append([v / m for v in sp["curve"]])
        oracles.append([v / m for v in sp["oracle"]])
    n = len(curves)
    avg = lambda cs: [sum(c[i] for c in cs) / n for i in range(len(fr))]
    return fr, avg(curves), avg(oracles), n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("reports", nargs="+")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    W, H, L, B, T, R = 900, 460, 60, 40, 50, 20
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    series = []
    for i, path in enumerate(a.reports):
        rep = json.load(open(path))
        fr, curve, oracle, n = mean_curves(rep)
        series.append((rep, fr, curve, oracle, n, COLOURS[i % len(COLOURS)], COLOUR_NAMES[i % len(COLOURS)]))
    ymax = 1.2
    X = lambda f: L + (W - L - R) * f / 1.0
    Y = lambda v: H - B - (H - B - T) * min(max(v, 0.0), ymax) / ymax
    d.rectangle([L, T, W - R, H - B], outline="black")
    for k in range(0, 13, 2):
        v = k / 10
        d.line([L, Y(v), W - R, Y(v)], fill=(225, 225, 225))
        d.text((L - 30, Y(v) - 6), f"{v:.1f}", fill="black")
    for k in range(0, 11, 2):
        d.text((X(k / 10) - 8, H - B + 6), f"{k / 10:.1f}", fill="black")
    d.text((W // 2 - 120, H - 16), "fraction of valid pixels removed", fill="black")
    d.line([X(0), Y(1.0), X(1.0), Y(1.0)], fill=(120, 120, 120), width=1)
    legend = ["grey: random order (1)"]
    for rep, fr, curve, oracle, n, col, cname in series:
        d.line([(X(f), Y(v)) for f, v in zip(fr, curve)], fill=col, width=3)
        d.line([(X(f), Y(v)) for f, v in zip(fr, oracle)], fill=col, width=1)
        legend.append(
            f"{cname}, {rep['precision']}: thick = by uncertainty, thin = oracle; mean ause_rel {rep['mean']['ause_rel']:.3f} ({n} scenes)"
        )
    d.text((L + 10, 8), "Sparsification: mean EPE of the remaining pixels / the scene's mean EPE", fill="black")
    for i, text in enumerate(legend):
        d.text((L + 10, T + 6 + 14 * i), text, fill="black")
    img.save(a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
