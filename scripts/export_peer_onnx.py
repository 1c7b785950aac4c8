#!/usr/bin/env python3
"""The project's own ONNX export of a float model file (safetensors, BatchNorm folded), for
the onnxruntime peer of `host-sim bench` (scripts/bench_peer.py).

    train/.venv/bin/python scripts/export_peer_onnx.py models/default.safetensors out/peer/model.onnx

Runs under the trainer's venv (torch): the graph is the trainer's plain-conv model
(`train/urs_model.py: plain_model`) carrying the file's tensors and its `urs_config`,
exported by `train/export.py: export_onnx` (opset 17, inputs `left`/`right` normalised
(u8 − 128) / 128, N×C×H×W; outputs `disp.full`, `unc.full`). The model that host-sim runs
as its f32 reference is the same network (docs/NETWORK.md); bench_peer.py checks the two
outputs against each other.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "train"))

import torch  # noqa: E402
from safetensors import safe_open  # noqa: E402
from safetensors.torch import load_file  # noqa: E402

from export import export_onnx  # noqa: E402
from urs_model import plain_model  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", help="safetensors with urs_config metadata")
    ap.add_argument("out", help="ONNX file to write")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    a = ap.parse_args()
    torch.set_num_threads(1)
    with safe_open(a.model, "pt") as f:
        meta = f.metadata() or {}
    if "urs_config" not in meta:
        raise SystemExit(f"{a.model}: no urs_config metadata")
    cfg = json.loads(meta["urs_config"])
    sd = load_file(a.model)
    m = plain_model(cfg, sd).eval()
    # A model trained with U forced to 0 says so in its origin (train/export.py).
    m.zero_unc = "U forced to 0" in meta.get("urs_origin", "")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    export_onnx(m, a.out, W=a.width, H=a.height)
    print(f"wrote {a.out} from {a.model} ({meta.get('urs_name', '?')}, zero_unc={m.zero_unc})")


if __name__ == "__main__":
    main()
