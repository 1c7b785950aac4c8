"""Which per-pixel signals rank the model's errors? A probe for issue #9 item 7 on procedural
validation pairs (never the shared real scenes).

    train/.venv/bin/python train/probe_unc_signals.py models/default.safetensors --pairs 64 \
        --json docs/results/uncertainty_signals.json

For each pair the model runs once (and once more on the mirrored, swapped pair for the
left-right check); each candidate is scored by the sparsification AUSE of the EPE of
`disp.full`, relative to a random order's (0 = oracle, 1 = random; `train.ause_rel`, the
figure `compare_val.py` and `host-sim eval` report), mean over pairs. Candidates:

- `unc.full`: the network's U, as shipped (the spec's `σ(f_unc(F_L, D_pred))`);
- `photometric`: |L(x) − R(x − d)| of the input images at the output disparity, box-filtered
  5×5 — matching evidence at the answer, computable from what the DEM already reads;
- `refine4`: |disp.full − 4·up(d4.pred)|, how far the 1/4 refinement moved the answer;
- `mono_gap`: |4·up(mutual.stereo1) − 4·up(mono.aligned)|, stereo against the mono branch;
- `edge`: the disparity's local gradient magnitude (a prior: errors sit at depth edges);
- `left_right`: |d_L(x) − d_R(x − d_L(x))|, the classical consistency check (twice the compute:
  a reference, not a product option);
- `rank_mean(a+b+…)`: the mean of the candidates' per-pixel ranks, a parameter-free combination.

The probe changes nothing in the network; it says which evidence an uncertainty head would
need to reach the issue's AUSE ≤ 0.4."""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_val import load  # noqa: E402
from train import ause_rel, full_res, normalise, val_set  # noqa: E402


def warp_right(r: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """R sampled at x − d (bilinear, border clamped): the right view seen from the left."""
    _, _, h, w = r.shape
    xs = torch.arange(w, dtype=torch.float32).view(1, 1, 1, w).expand_as(d) - d
    ys = torch.arange(h, dtype=torch.float32).view(1, 1, h, 1).expand_as(d)
    grid = torch.stack([xs[:, 0] / (w - 1) * 2 - 1, ys[:, 0] / (h - 1) * 2 - 1], dim=-1)
    return F.grid_sample(r, grid, mode="bilinear", padding_mode="border", align_corners=True)


def ranks(x: torch.Tensor) -> torch.Tensor:
    out = torch.empty_like(x)
    out[torch.argsort(x)] = torch.arange(x.numel(), dtype=x.dtype)
    return out / max(x.numel() - 1, 1)


@torch.no_grad()
def signals(model, l, r):
    """Candidate maps (1×1×H×W each) for one pair, and the output disparity."""
    ln, rn = normalise(l), normalise(r)
    out = model(ln, rn)
    d = out["disp.full"]
    lf, rf = ln, rn
    photo = F.avg_pool2d((lf - warp_right(rf, d)).abs(), 5, stride=1, padding=2, count_include_pad=False)
    gx = F.pad((d[..., :, 1:] - d[..., :, :-1]).abs(), (0, 1, 0, 0))
    gy = F.pad((d[..., 1:, :] - d[..., :-1, :]).abs(), (0, 0, 0, 1))
    edge = F.max_pool2d(gx + gy, 5, stride=1, padding=2)
    # Right view's disparity: the mirrored, swapped pair is an ordinary left-reference pair.
    out_r = model(torch.flip(rn, [-1]), torch.flip(ln, [-1]))
    d_r = torch.flip(out_r["disp.full"], [-1])
    # d_R seen from the left: sample d_R at x − d_L.
    lr = (d - warp_right(d_r, d)).abs()
    c = {
        "unc.full": out["unc.full"],
        "photometric": photo,
        "refine4": (d - full_res(out["d4.pred"], 4)).abs(),
        "mono_gap": (full_res(out["mutual.stereo1"], 4) - full_res(out["mono.aligned"], 4)).abs(),
        "edge": edge,
        "left_right": lr,
    }
    return c, d


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model")
    ap.add_argument("--pairs", type=int, default=64)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=160)
    ap.add_argument("--dmax", type=int, default=160)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    name, model = load(args.model)
    model.eval()
    ls, rs, ds = val_set(args.pairs, args.width, args.height, args.dmax, seed=args.seed)
    combos = [("photometric", "edge"), ("unc.full", "photometric"), ("unc.full", "photometric", "edge"),
              ("photometric", "refine4", "edge"), ("unc.full", "photometric", "refine4", "mono_gap", "edge")]
    scores: dict[str, list[float]] = {}
    for i in range(args.pairs):
        c, d = signals(model, ls[i:i + 1], rs[i:i + 1])
        gt = ds[i:i + 1].float()
        valid = (gt >= 0) & (gt < min(args.dmax, model.cfg["dmax"]))
        if valid.sum() <= 100:
            continue
        err = (d - gt).abs()[valid]
        flat = {k: v[valid] for k, v in c.items()}
        for k, v in flat.items():
            scores.setdefault(k, []).append(ause_rel(v, err))
        rk = {k: ranks(v) for k, v in flat.items()}
        for combo in combos:
            key = "rank_mean(" + "+".join(combo) + ")"
            scores.setdefault(key, []).append(ause_rel(sum(rk[k] for k in combo) / len(combo), err))
    res = {k: float(np.nanmean(v)) for k, v in scores.items()}
    n = len(next(iter(scores.values())))
    print(f"{name}: {n} procedural pairs {args.width}x{args.height}, GT < {args.dmax} px, seed {args.seed}")
    print(f"{'signal':52} AUSE / random (mean over pairs; lower is better)")
    for k, v in res.items():
        print(f"{k:52} {v:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"model": args.model, "name": name, "pairs": n, "width": args.width, "height": args.height,
                       "dmax": args.dmax, "seed": args.seed, "ause_rel": res}, f, indent=1)


if __name__ == "__main__":
    main()
