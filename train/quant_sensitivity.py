"""Which layers' int8 rounding moves the output most? Fake-quantises (qat.py's model of the
int8 engine) all layers, or all but a group, and reports the mean |disp - disp_float| on
procedural validation pairs (never the shared scenes).

    train/.venv/bin/python train/quant_sensitivity.py --ckpt train/runs/tiny0/ckpt.pt
"""
from __future__ import annotations

import argparse
import os
import re
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from qat import FakeQuant, enable_fake_quant, load_plain  # noqa: E402
from train import normalise, val_set  # noqa: E402

GROUPS = {
    "features (fnet)": r"^fnet\.",
    "context (cnet)": r"^cnet",
    "1/16 regulariser (reg16)": r"^reg16\.",
    "reg16.cls logits": r"^reg16\.cls$",
    "GRU 1/16": r"^gru16\.",
    "GRU 1/8": r"^gru8\.",
    "GRU 1/4": r"^gru4\.",
    "UGRSM": r"^ugrsm",
    "mono + mutual + DEM": r"^(mono|mutual|dem)\.",
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    args = ap.parse_args()
    torch.set_num_threads(1)
    model, cfg, _ = load_plain(args.ckpt, "cpu")
    model.eval()
    l, r, _ = val_set(args.pairs, args.width, args.height, cfg["dmax"], seed=777)
    l, r = normalise(l), normalise(r)
    with torch.no_grad():
        ref = model(l, r)["disp.full"]
        enable_fake_quant(model)
        mods = {n: model.net.layers[n.replace(".", "__")] for n in model.net.order}
        # Ranges from the same frames (calibration), then frozen.
        model.train()
        model(l, r)
        model.eval()
        fqs = {n: m.fq for n, m in mods.items()}

        def run(active):
            for n, m in mods.items():
                m.fq = fqs[n] if active(n) else None
            out = model(l, r)["disp.full"]
            return (out - ref).abs().mean().item(), ((out - ref).abs() > 1).float().mean().item() * 100

        e, b = run(lambda n: True)
        print(f"{'all layers':<34} EPE vs float {e:.3f} px, bad-1 {b:.1f} %")
        for g, pat in GROUPS.items():
            rx = re.compile(pat)
            e1, b1 = run(lambda n: not rx.match(n))
            e2, b2 = run(lambda n: bool(rx.match(n)))
            print(f"all but {g:<26} {e1:.3f} px, {b1:.1f} % | only it {e2:.3f} px, {b2:.1f} %")


if __name__ == "__main__":
    main()
