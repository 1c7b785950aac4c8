"""Pre-renders training pairs into shards, with parallel workers, so the optimiser never
waits on the renderer (data.py costs ~0.3 s a pair on one core).

    train/.venv/bin/python train/make_cache.py --pairs 20000 --workers 2   # resumable

A shard `train/cache/pairs/W×H_dDMAX/shard_NNNNN.npz` holds `SHARD` pairs rendered from the
seed `(seed, NNNNN)` — the same shard index always gives the same pairs, so a half-written
cache is completed by running the command again, and existing shards are skipped. Arrays:
`left`, `right` uint8 `[n, H, W]`; `disp`, `disp_r` uint16 `[n, H, W]` = disparity × 64
(left view, and right view for the mirror augmentation). The trainer (`train.py --cache`)
reads whatever shards exist, also while this command is still writing new ones.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from multiprocessing import Pool

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from data import make_pair, texture_bank  # noqa: E402

SHARD = 32
DISP_SCALE = 64.0  # uint16 fixed point: 1/64 px, up to 1023 px


def cache_dir(root, W, H, dmax):
    return os.path.join(root, f"{W}x{H}_d{dmax}")


def shard_path(d, i):
    return os.path.join(d, f"shard_{i:05d}.npz")


def render_shard(job):
    d, i, W, H, dmax, seed = job
    path = shard_path(d, i)
    if os.path.exists(path):
        return i, 0.0
    t = time.time()
    rng = np.random.default_rng([seed, i])
    ls, rs, dl, dr = zip(*(make_pair(rng, W, H, dmax, right_gt=True) for _ in range(SHARD)))
    enc = lambda x: np.clip(np.round(np.stack(x) * DISP_SCALE), 0, 65535).astype(np.uint16)
    tmp = path + ".tmp.npz"
    np.savez(tmp, left=np.stack(ls), right=np.stack(rs), disp=enc(dl), disp_r=enc(dr))
    os.replace(tmp, path)
    return i, time.time() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=os.path.join(HERE, "cache", "pairs"))
    ap.add_argument("--pairs", type=int, default=20000)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=160)
    ap.add_argument("--dmax", type=int, default=160)
    ap.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2)))
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    if texture_bank() is None:
        print("warning: no texture bank (train/fetch_textures.py): procedural textures only", flush=True)
    d = cache_dir(args.root, args.width, args.height, args.dmax)
    os.makedirs(d, exist_ok=True)
    n = (args.pairs + SHARD - 1) // SHARD
    todo = [(d, i, args.width, args.height, args.dmax, args.seed) for i in range(n)
            if not os.path.exists(shard_path(d, i))]
    print(f"{d}: {n - len(todo)} of {n} shards present, rendering {len(todo)} with {args.workers} workers",
          flush=True)
    t0, done = time.time(), 0
    with Pool(args.workers) as pool:
        for i, dt in pool.imap_unordered(render_shard, todo):
            done += 1
            if done % 10 == 0 or done == len(todo):
                rate = done * SHARD / (time.time() - t0)
                print(f"  {done}/{len(todo)} shards, {rate:.1f} pairs/s", flush=True)


if __name__ == "__main__":
    main()
