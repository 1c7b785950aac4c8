"""Parity fixture for the Rust float reference: tests/fixtures/parity/{model,io}.safetensors.

    train/.venv/bin/python train/make_fixture.py                 # seeded random init
    train/.venv/bin/python train/make_fixture.py --ckpt train/runs/tiny0/ckpt.pt

model.safetensors: a folded model of the DEFAULT config (a trained checkpoint if given,
else a fixed-seed random init whose BatchNorm statistics are first calibrated by a few
forward passes on procedural pairs, so activations are not degenerate).
io.safetensors: `left`, `right` (f32 [C,H,W], raw pixel values 0..255) of a procedural pair
and every stage output of docs/NETWORK.md ("Stage outputs"), computed by the folded
plain-conv model in float64 and stored as f32 ([H_s, W_s]; `dem.slant` [2, H4, W4]).

The only discontinuous step of the forward pass is the mono fit mask `U4 < conf_threshold`;
the script picks the pair so that no `U4` lies within `--margin` of the threshold (an f32
implementation then selects the same pixels) and records that margin in the metadata.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch
from safetensors.torch import save_file

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from data import make_pair  # noqa: E402
from urs_model import (URSStereo, config_json, default_config, fold_state_dict,  # noqa: E402
                       plain_model, stage_output_names)

REPO = os.path.dirname(HERE)


@torch.no_grad()
def calibrate_bn(model: URSStereo, rng, passes=8, W=128, H=64):
    """Sets BatchNorm running statistics from procedural pairs (random init only)."""
    model.train()
    for mod in model.modules():
        if isinstance(mod, (torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
            mod.reset_running_stats()
            mod.momentum = None  # cumulative average over the calibration passes
    for _ in range(passes):
        ls, rs = [], []
        for _ in range(4):
            l, r, _ = make_pair(rng, W, H, model.cfg["dmax"])
            ls.append(l)
            rs.append(r)
        lt = (torch.from_numpy(np.stack(ls))[:, None].float() - 128) / 128
        rt = (torch.from_numpy(np.stack(rs))[:, None].float() - 128) / 128
        model(lt, rt)
    model.eval()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", help="trained checkpoint (default: seeded random init)")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=64)
    ap.add_argument("--dmin-max", type=float, default=40.0,
                    help="require GT disparities of at least this many px (exercise the volume)")
    ap.add_argument("--margin", type=float, default=1e-3)
    ap.add_argument("--out", default=os.path.join(REPO, "tests", "fixtures", "parity"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    assert args.width % 16 == 0 and args.height % 16 == 0

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    if args.ckpt:
        ck = torch.load(args.ckpt, map_location="cpu", weights_only=False)
        cfg = ck["config"]
        if cfg != default_config():
            raise SystemExit("the parity fixture uses the DEFAULT config")
        model = URSStereo(cfg)
        model.load_state_dict(ck["model"])
        model.eval()
        origin = (f"trained: run {ck.get('name', '?')}, {ck['step']} steps, procedural data; "
                  f"fixture by train/make_fixture.py")
        name = f"parity-fixture-{ck.get('name', 'trained')}"
    else:
        cfg = default_config()
        model = URSStereo(cfg)
        calibrate_bn(model, rng)
        origin = (f"seeded: torch.manual_seed({args.seed}) default init, BatchNorm calibrated on "
                  f"8x4 procedural pairs 128x64, folded; train/make_fixture.py")
        name = "parity-fixture-seeded"
    sd = fold_state_dict(model)
    plain = plain_model(cfg, sd).double().eval()

    # pick a procedural pair: large disparities present, no U4 near the threshold
    for attempt in range(200):
        l, r, d = make_pair(rng, args.width, args.height, cfg["dmax"])
        if d.max() < args.dmin_max:
            continue
        lt = torch.from_numpy(l.astype(np.float64))[None, None]
        rt = torch.from_numpy(r.astype(np.float64))[None, None]
        with torch.no_grad():
            out = plain((lt - 128) / 128, (rt - 128) / 128)
        margin = (out["u4"] - cfg["conf_threshold"]).abs().min().item()
        if margin >= args.margin:
            break
    else:
        raise SystemExit("no pair with a safe threshold margin found")

    os.makedirs(args.out, exist_ok=True)
    save_file(sd, os.path.join(args.out, "model.safetensors"), metadata={
        "urs_config": config_json(cfg), "urs_origin": origin, "urs_name": name})
    io = {"left": torch.from_numpy(l.astype(np.float32))[None].contiguous(),
          "right": torch.from_numpy(r.astype(np.float32))[None].contiguous()}
    for k in stage_output_names(cfg):
        v = out[k][0]
        if k != "dem.slant":
            v = v[0]
        io[k] = v.float().contiguous()
    mask_px = int((out["u4"] < cfg["conf_threshold"]).sum().item())
    meta = {
        "origin": "train/make_fixture.py: folded model run in float64 (torch), stored as f32",
        "model": origin,
        "seed": str(args.seed),
        "pair": f"data.make_pair(np.random.default_rng({args.seed})) attempt {attempt}, "
                f"{args.width}x{args.height}, GT disparity {d.min():.2f}..{d.max():.2f} px",
        "torch": torch.__version__,
        "numpy": np.__version__,
        "u4_threshold_margin": f"{margin:.3e}",
        "u4_confident_pixels": str(mask_px),
        "outputs": ",".join(stage_output_names(cfg)),
        "gt_disparity_max": f"{d.max():.3f}",
    }
    save_file(io, os.path.join(args.out, "io.safetensors"), metadata=meta)
    sizes = {f: os.path.getsize(os.path.join(args.out, f)) for f in ("model.safetensors", "io.safetensors")}
    print(json.dumps(meta, indent=1))
    print("sizes:", sizes)
    for k in stage_output_names(cfg):
        v = io[k]
        print(f"  {k:16s} {tuple(v.shape)}  min {v.min():9.4f}  max {v.max():9.4f}  mean {v.mean():9.4f}")


if __name__ == "__main__":
    main()
