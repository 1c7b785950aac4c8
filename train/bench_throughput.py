"""Training samples per second on this machine, variants side by side in one run (blocks
of steps interleaved, so load from other processes hits every variant alike).

    OMP_NUM_THREADS=1 train/.venv/bin/python train/bench_throughput.py --cache train/cache/pairs/320x160_d160

Variants: `render` — the old pipeline (a pool refreshed by one freshly rendered scene per
step, rendered in the training process); `cache` — shards of make_cache.py; `cache+cl` —
the same with channels-last tensors.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train import ScenePool, ShardPool, normalise, train_step  # noqa: E402
from urs_model import URSStereo, default_config  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", required=True)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--batch", type=int, default=8)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = default_config()
    cfg["dmax"] = 160
    rng = np.random.default_rng(0)
    render = ScenePool(rng, 64, 256, 128, cfg["dmax"], 1)
    render.size = 16
    render.fill()
    render.size = 64
    cache = ShardPool(rng, a.cache, 256, 128, cfg["dmax"], keep=16)
    variants = {"render": (render, False), "cache": (cache, False), "cache+cl": (cache, True)}
    models = {}
    for name, (_, cl) in variants.items():
        torch.manual_seed(0)
        m = URSStereo(cfg)
        if cl:  # 2D convs only (the 1/16 regulariser's 3D convs have no channels-last form)
            for mod in m.modules():
                if isinstance(mod, torch.nn.Conv2d):
                    mod.to(memory_format=torch.channels_last)
        models[name] = (m, torch.optim.AdamW(m.parameters(), lr=1e-4))
    tau = torch.nn.Parameter(torch.tensor(1.5))
    rates = {k: [] for k in variants}
    for b in range(a.blocks + 1):
        for name, (pool, cl) in variants.items():
            m, opt = models[name]
            t = time.time()
            for _ in range(a.steps):
                if isinstance(pool, ScenePool):
                    pool.refresh()
                l, r, d = pool.batch(a.batch)
                l, r = normalise(l), normalise(r)
                if cl:
                    l, r = l.contiguous(memory_format=torch.channels_last), r.contiguous(memory_format=torch.channels_last)
                train_step(m, opt, l, r, d, cfg, tau)
            if b > 0:  # the first block warms up
                rates[name].append(a.steps * a.batch / (time.time() - t))
    base = np.median(rates["render"])
    print("| variant | samples/s (median of blocks) | vs render |")
    print("|---|---:|---:|")
    for k, v in rates.items():
        print(f"| {k} | {np.median(v):.2f} | {np.median(v) / base:.2f}x |")


if __name__ == "__main__":
    main()
