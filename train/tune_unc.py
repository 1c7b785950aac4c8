"""How well can the UGRSM uncertainty rank errors, for a given pseudo-target? A cheap
probe for tuning L_unc (beta, the error's scale) on procedural validation pairs.

    train/.venv/bin/python train/tune_unc.py train/runs/v2/ckpt.pt --beta 0.5 --target scale --steps 300

From a checkpoint, every weight is frozen except the uncertainty branch of both UGRSM
modules (`ugrsm{8,4}.conv` trunk and `ugrsm{8,4}.unc`, BatchNorm in eval mode); that branch
is trained with L_unc alone, `U_gt = 1 - exp(-beta * e)`, e the error of D_pred in pixels of
the scale (`--target scale`, the spec's loss as trained today) or of the full frame
(`--target full`). The AUSE/random of the shipped output `unc.full` against the EPE of
`disp.full` is measured before and after on procedural validation pairs (seed 4242, as in
compare_val.py). The probe isolates the uncertainty head: in the campaign the trunk is
shared with the offset head and U also gates the centre shift, so the figure here says
what the target makes learnable, not what a joint run will reach."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train import ShardPool, evaluate, full_res, normalise, val_set  # noqa: E402
from urs_model import URSStereo  # noqa: E402


def unc_loss(out, gt, dmax, beta, target):
    valid = ((gt >= 0) & (gt < dmax)).float()
    total = 0.0
    for s in (8, 4):
        err = (full_res(out[f"d{s}.pred"].detach(), s) - gt).abs() * valid
        e = F.avg_pool2d(err, s)
        if target == "scale":
            e = e / s
        vs = F.avg_pool2d(valid, s)
        u_gt = 1.0 - torch.exp(-beta * e)
        bce = F.binary_cross_entropy_with_logits(out[f"_u{s}.logit"], u_gt, reduction="none")
        total = total + (bce * vs).sum() / vs.sum().clamp(min=1.0)
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ckpt")
    ap.add_argument("--beta", type=float, default=1.0)
    ap.add_argument("--target", choices=("scale", "full"), default="scale")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--cache", default="train/cache/pairs/320x160_d160")
    ap.add_argument("--val-pairs", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="append the result as one JSON line to this file")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    ck = torch.load(args.ckpt, map_location="cpu", weights_only=False)
    cfg = ck["config"]
    model = URSStereo(cfg, zero_unc=False)
    model.load_state_dict(ck["model"])
    model.eval()
    train_names = [f"ugrsm{s}__{part}" for s in (8, 4) for part in ("conv", "unc")]
    params = []
    for name, mod in model.net.layers.items():
        on = name in train_names
        for p in mod.parameters():
            p.requires_grad_(on)
            if on:
                params.append(p)
    if len(params) < 4:
        raise SystemExit(f"uncertainty layers not found (looked for {train_names})")
    opt = torch.optim.Adam(params, lr=args.lr)
    val = val_set(args.val_pairs, 320, 160, cfg["dmax"], seed=4242)
    before = evaluate(model, val, "cpu")
    rng = np.random.default_rng(args.seed + 77)
    pool = ShardPool(rng, args.cache, 256, 128, cfg["dmax"], keep=16)
    t0 = time.time()
    losses = []
    for step in range(args.steps):
        l, r, d = pool.batch(args.batch)
        out = model(normalise(l), normalise(r), aux=True)
        loss = unc_loss(out, d, cfg["dmax"], args.beta, args.target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    after = evaluate(model, val, "cpu")
    res = {"ckpt": args.ckpt, "step": ck["step"], "beta": args.beta, "target": args.target,
           "steps": args.steps, "lr": args.lr, "loss_first50": float(np.mean(losses[:50])),
           "loss_last50": float(np.mean(losses[-50:])), "ause_before": before["val_ause_rel"],
           "ause_after": after["val_ause_rel"], "corr_before": before["val_unc_corr"],
           "corr_after": after["val_unc_corr"], "epe_before": before["val_epe"], "epe_after": after["val_epe"],
           "seconds": time.time() - t0}
    print(json.dumps(res))
    if args.json:
        with open(args.json, "a") as f:
            f.write(json.dumps(res) + "\n")


if __name__ == "__main__":
    main()
