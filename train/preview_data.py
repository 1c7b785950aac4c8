"""Writes docs/img/training_samples.png: procedural pairs (left | right | GT disparity).

    train/.venv/bin/python train/preview_data.py [--n 6] [--seed 3]

GT colour: dark blue = 0 px, through green and yellow to white = Dmax (128 px).
"""
from __future__ import annotations

import argparse
import os
import struct
import sys
import zlib

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from data import make_pair  # noqa: E402


def write_png(path: str, rgb: np.ndarray):
    """Minimal RGB8 PNG writer (no imaging dependency)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def colourise(d: np.ndarray, dmax: float) -> np.ndarray:
    t = np.clip(d / dmax, 0, 1) ** 0.5  # most disparities are small: stretch the low end
    stops = np.array([[20, 20, 90], [30, 110, 200], [40, 190, 90], [240, 220, 40], [255, 255, 255]], float)
    x = t * (len(stops) - 1)
    i = np.clip(np.floor(x).astype(int), 0, len(stops) - 2)
    w = (x - i)[..., None]
    return (stops[i] * (1 - w) + stops[i + 1] * w).astype(np.uint8)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(HERE), "docs", "img", "training_samples.png"))
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    gap = 4
    rows = []
    for _ in range(args.n):
        l, r, d = make_pair(rng, args.width, args.height, 128)
        g = lambda a: np.repeat(a[..., None], 3, axis=2)  # noqa: E731
        sep = np.full((args.height, gap, 3), 255, np.uint8)
        rows.append(np.concatenate([g(l), sep, g(r), sep, colourise(d, 128.0)], axis=1))
        rows.append(np.full((gap, rows[-1].shape[1], 3), 255, np.uint8))
    img = np.concatenate(rows[:-1], axis=0)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    write_png(args.out, img)
    print(f"wrote {args.out} ({img.shape[1]}x{img.shape[0]})")


if __name__ == "__main__":
    main()
