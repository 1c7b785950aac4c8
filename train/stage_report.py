"""Per-stage bad-2 (%) on the fixed procedural validation pairs, and each GRU's gate
saturation, for checkpoints side by side — the training-side view of `host-sim eval --stages`.

    train/.venv/bin/python train/stage_report.py train/runs/v2/ckpt.pt [more.pt ...] [--pairs 16]
"""
from __future__ import annotations

import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train import SAT, evaluate, normalise, stage_outputs, val_set  # noqa: E402
from urs_model import URSStereo  # noqa: E402


def load(path):
    ck = torch.load(path, map_location="cpu", weights_only=False)
    m = URSStereo(ck["config"], zero_unc=ck.get("zero_unc", False))
    m.load_state_dict(ck["model"])
    return m.eval(), ck


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ckpts", nargs="+")
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=128)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cols = []
    for p in a.ckpts:
        m, ck = load(p)
        val = val_set(a.pairs, a.width, a.height, m.cfg["dmax"])
        res = evaluate(m, val, "cpu")
        m.track_gates = True
        with torch.no_grad():
            out = m(normalise(val[0][:4]), normalise(val[1][:4]))
        for k in [k for k in out if k.startswith("_gate")]:
            res[f"sat {k[5:]}"] = 100.0 * (out[k].abs() > SAT).float().mean().item()
        cols.append((f"{ck.get('name', os.path.basename(p))}@{ck['step']}", res))
    keys = [f"val.{k}" for k, _ in stage_outputs(cols[0][1] and load(a.ckpts[0])[0].cfg)]
    keys += sorted({k for _, r in cols for k in r if k.startswith("sat ")})
    print("| stage (bad-2 %; sat = % gate pre-activations beyond ±6) | " + " | ".join(c for c, _ in cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for k in keys:
        print(f"| {k.replace('val.', '')} | " + " | ".join(f"{r.get(k, float('nan')):.2f}" for _, r in cols) + " |")
    print("| val EPE px | " + " | ".join(f"{r['val_epe']:.3f}" for _, r in cols) + " |")


if __name__ == "__main__":
    main()
