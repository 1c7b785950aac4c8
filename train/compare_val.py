"""Several models side by side on one set of procedural validation pairs (never the
shared real scenes): EPE, D1, AUSE/random and the bad-2 of every stage output.

    train/.venv/bin/python train/compare_val.py models/default.safetensors \
        train/runs/v2/ckpt.pt train/runs/v2-zero-unc/ckpt.pt --pairs 64 --dmax 160

A model is a training checkpoint (`ckpt.pt`, BatchNorm model in eval mode) or a folded
`.safetensors` export (its `urs_config` metadata gives the config). Every model is scored
on the same pixels: GT in [0, --dmax), so a model with a smaller Dmax pays for the range
it cannot reach. The pairs come from the training renderer with a seed of their own
(default 4242, not the trainer's validation seed 12345 and not a cache seed)."""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train import evaluate, stage_outputs, val_set  # noqa: E402
from urs_model import URSStereo, plain_model  # noqa: E402


def load(spec: str) -> tuple[str, URSStereo]:
    """`PATH` or `PATH#d4=3,d8=1,mutual=2`: the model with its iteration counts changed at
    inference (the GRUs share their weights across iterations, so any count runs)."""
    path, _, over = spec.partition("#")
    name, m = _load(path)
    for item in filter(None, over.split(",")):
        key, _, val = item.partition("=")
        n = int(val)
        if key == "mutual":
            m.cfg["mutual_iters"] = n
        else:
            m.cfg["stages"][{"d16": 0, "d8": 1, "d4": 2}[key]]["iters"] = n
    return (f"{name}#{over}" if over else name), m


def _load(path: str) -> tuple[str, URSStereo]:
    if path.endswith(".safetensors"):
        from safetensors import safe_open
        from safetensors.torch import load_file
        with safe_open(path, "pt") as f:
            meta = f.metadata()
        cfg = json.loads(meta["urs_config"])
        m = plain_model(cfg, load_file(path))
        # A `--zero-unc` run's export says so in its origin (as host-sim reads it): run it with
        # U ≡ 0 as it was trained, not with its untrained uncertainty head.
        m.zero_unc = "U forced to 0" in meta.get("urs_origin", "")
        return meta.get("urs_name", os.path.basename(path)), m
    ck = torch.load(path, map_location="cpu", weights_only=False)
    m = URSStereo(ck["config"], zero_unc=ck.get("zero_unc", False))
    m.load_state_dict(ck["model"])
    name = os.path.basename(os.path.dirname(path)) or path
    return f"{name}@{ck['step']}", m


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--pairs", type=int, default=64)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=160)
    ap.add_argument("--dmax", type=int, default=160, help="largest GT disparity rendered and scored")
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    val = val_set(args.pairs, args.width, args.height, args.dmax, seed=args.seed)
    results = {}
    for p in args.models:
        name, m = load(p)
        r = evaluate(m, val, "cpu", mask_dmax=args.dmax)
        r["dmax"] = m.cfg["dmax"]
        results[name] = r
    names = list(results)
    print(f"{args.pairs} procedural pairs {args.width}x{args.height}, GT < {args.dmax} px, seed {args.seed}")
    print(f"{'':22}" + "".join(f"{n[:18]:>20}" for n in names))
    rows = [("model Dmax", "dmax", "{:.0f}"), ("EPE px", "val_epe", "{:.3f}"), ("D1 %", "val_d1", "{:.2%}"),
            ("AUSE / random", "val_ause_rel", "{:.3f}"), ("corr(U, err)", "val_unc_corr", "{:.3f}")]
    for label, k, fmt in rows:
        print(f"{label:22}" + "".join(f"{fmt.format(results[n][k]):>20}" for n in names))
    print("bad-2 % per stage output (up-sampled to full resolution)")
    keys = [k for k in results[names[0]] if k.startswith("val.")]
    for k in keys:
        print(f"  {k[4:]:20}" + "".join(f"{results[n].get(k, float('nan')):>20.2f}" for n in names))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"pairs": args.pairs, "width": args.width, "height": args.height, "dmax": args.dmax,
                       "seed": args.seed, "models": results}, f, indent=1)


if __name__ == "__main__":
    main()
