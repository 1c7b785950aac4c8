"""Checkpoint -> folded safetensors (+ ONNX opset 17).

    train/.venv/bin/python train/export.py train/runs/tiny0/ckpt.pt --out out/urs_tiny0
        writes out/urs_tiny0.safetensors and out/urs_tiny0.onnx

The safetensors file holds exactly the layer-table tensors `{name}.weight` / `{name}.bias`
(f32, BatchNorm folded) and the metadata `urs_config`, `urs_origin`, `urs_name`.
Before writing, the folded plain-conv model is checked against the BatchNorm model in eval
mode on procedural pairs (max |Δ| of every stage output).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from data import make_pair  # noqa: E402
from urs_model import (URSStereo, config_json, fold_state_dict, plain_model,  # noqa: E402
                       stage_output_names)


def normalise(u8):
    return (torch.as_tensor(np.ascontiguousarray(u8)).float() - 128.0) / 128.0


@torch.no_grad()
def check_folding(model: URSStereo, sd, W=128, H=64, n=2, seed=7, tol=1e-3):
    """Folded (plain conv, f64) vs BatchNorm model (eval, f64) on procedural pairs."""
    bn = URSStereo(model.cfg, zero_unc=model.zero_unc)
    bn.load_state_dict(model.state_dict())
    bn = bn.double().eval()
    plain = plain_model(model.cfg, sd).double().eval()
    plain.zero_unc = model.zero_unc
    rng = np.random.default_rng(seed)
    worst = {}
    for _ in range(n):
        l, r, _ = make_pair(rng, W, H, model.cfg["dmax"])
        lt = normalise(l)[None, None].double()
        rt = normalise(r)[None, None].double()
        a, b = bn(lt, rt), plain(lt, rt)
        for k in stage_output_names(model.cfg):
            worst[k] = max(worst.get(k, 0.0), (a[k] - b[k]).abs().max().item())
    bad = {k: v for k, v in worst.items() if v > tol}
    return worst, bad


class OnnxWrap(torch.nn.Module):
    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, left, right):
        o = self.m(left, right)
        return o["disp.full"], o["unc.full"]


def export_onnx(model: URSStereo, path: str, W=320, H=240):
    wrap = OnnxWrap(model).eval()
    l = torch.zeros(1, model.cfg["c_in"], H, W)
    r = torch.zeros(1, model.cfg["c_in"], H, W)
    kwargs = dict(input_names=["left", "right"], output_names=["disp.full", "unc.full"],
                  opset_version=17,
                  dynamic_axes={"left": {2: "H", 3: "W"}, "right": {2: "H", 3: "W"},
                                "disp.full": {2: "H", 3: "W"}, "unc.full": {2: "H", 3: "W"}})
    try:
        torch.onnx.export(wrap, (l, r), path, dynamo=False, **kwargs)
    except TypeError:  # older torch without the `dynamo` switch
        torch.onnx.export(wrap, (l, r), path, **kwargs)
    import onnx
    onnx.checker.check_model(onnx.load(path))
    try:
        import onnxruntime as ort
    except ImportError:
        print("onnxruntime not installed: ONNX graph checked, outputs not compared")
        return
    # compare with torch at the export size and at another size (dynamic H, W)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    g = torch.Generator().manual_seed(0)
    for (h, w) in ((H, W), (64, 128)):
        lt = torch.rand(1, model.cfg["c_in"], h, w, generator=g) * 2 - 1
        rt = torch.roll(lt, -6, 3)
        with torch.no_grad():
            d_ref, u_ref = wrap(lt, rt)
        d, u = sess.run(None, {"left": lt.numpy(), "right": rt.numpy()})
        ed = float(abs(d - d_ref.numpy()).max())
        eu = float(abs(u - u_ref.numpy()).max())
        print(f"onnxruntime vs torch at {w}x{h}: max |d| diff {ed:.2e}, |u| diff {eu:.2e}")
        if ed > 1e-2 or eu > 1e-3:
            raise SystemExit("ONNX export does not match torch")


def data_description(ck) -> str:
    """What the run trained on: cache runs (`--cache`) and in-loop runs whose checkpoint records
    the texture bank (`photo_textures`) saw the photographs; older in-loop checkpoints say
    nothing, so they are described as procedural."""
    a = ck.get("args", {})
    if a.get("cache") or ck.get("photo_textures"):
        return "procedural geometry with procedural and photographic textures (train/data.py, train/DATA-SOURCES.md)"
    return "procedural data (train/data.py)"


def fine_tune_description(ck) -> str:
    """For a run started from another checkpoint (`--init`): where from, and what it trained
    (`--train-only`, `--robust-refine`); empty for a run from scratch."""
    a = ck.get("args", {})
    if not a.get("init"):
        return ""
    parts = [f"from {os.path.basename(a['init'])}"]
    if a.get("train_only"):
        parts.append(f"training only {a['train_only']}")
    if a.get("robust_refine"):
        parts.append(f"refinement L1 truncated at {a['robust_refine']:g} px")
    return " (fine-tune " + ", ".join(parts) + ")"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ckpt")
    ap.add_argument("--out", required=True, help="output path without extension")
    ap.add_argument("--name", help="urs_name (default: the run name)")
    ap.add_argument("--no-onnx", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)

    ck = torch.load(args.ckpt, map_location="cpu", weights_only=False)
    cfg = ck["config"]
    model = URSStereo(cfg, zero_unc=ck.get("zero_unc", False))
    model.load_state_dict(ck["model"])
    model.eval()
    sd = fold_state_dict(model)
    worst, bad = check_folding(model, sd)
    print("fold check (max |folded - BN eval|):",
          ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    if bad:
        raise SystemExit(f"folding check failed: {bad}")
    run = ck.get("name", os.path.basename(os.path.dirname(os.path.abspath(args.ckpt))))
    meta = {
        "urs_config": config_json(cfg),
        "urs_origin": f"trained: run {run}, {ck['step']} steps{fine_tune_description(ck)}, {data_description(ck)}"
                      + (", U forced to 0" if ck.get("zero_unc") else ""),
        "urs_name": args.name or f"urs-tiny-{run}",
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    save_file(sd, args.out + ".safetensors", metadata=meta)
    print(f"wrote {args.out}.safetensors ({len(sd)} tensors, "
          f"{sum(v.numel() for v in sd.values())} parameters)")
    if not args.no_onnx:
        plain = plain_model(cfg, sd).eval()
        plain.zero_unc = ck.get("zero_unc", False)
        export_onnx(plain, args.out + ".onnx")
        print(f"wrote {args.out}.onnx (opset 17, inputs left/right normalised, "
              f"outputs disp.full, unc.full)")
    print(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
