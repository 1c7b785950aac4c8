"""Quantisation-aware fine-tuning of a trained run (see docs/training.md, "QAT").

    train/.venv/bin/python train/qat.py --init tiny0 --name tiny0-qat --minutes 35
    train/.venv/bin/python train/qat.py --name tiny0-qat --minutes 35 --resume

Why: the int8 engine adds rounding noise at every layer output, and the trained float model
is sensitive to small perturbations (one grey level of input noise already moves its output
by a third of a pixel on the shared scenes). Fine-tuning under the same noise makes the
float weights robust to it, so the int8 engine tracks the float reference more closely.

What is simulated (the int8 engine's numerics, `docs/QUANTIZATION.md`):
- every conv's weights: symmetric per output channel, int8 in ±127 (straight-through);
- every conv's output: per-tensor affine int8 over a running min/max of that output; a conv
  followed by ReLU in the layer table is quantised over [0, max], which is exactly the
  engine's fused ReLU + requantisation;
- the inputs: ±1 grey level of random noise (sensor noise; the same sensitivity).
Not simulated: the element-wise sites (GRU gate products, concatenations), the LUTs and the
fixed-point disparity state; they add noise of the same kind and size.

BatchNorm is folded before fine-tuning (the engine's view). The checkpoint is written in the
BatchNorm layout with identity BatchNorm, so `export.py` and `make_fixture.py` read it as any
other run. Never trains or validates on ../shared/data/stereo.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
import time

import numpy as np
import torch
from tqdm import tqdm

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train import (ScenePool, evaluate, lr_at, normalise, save, sequence,  # noqa: E402
                   train_step, val_set)
from urs_model import ConvBN, URSStereo, fold_state_dict, plain_model  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

# Layers whose output the engine passes through a fused ReLU (core/src/network.rs, Act::Relu;
# the depthwise half of a separable block with an activation is linear).
RELU_LAYERS = re.compile(
    r"^(fnet\.stem|fnet\.(down|res)\d+\.(dw|pw)|reg16\.conv[01]|ugrsm\d+\.conv|gru\d+\.enc"
    r"|gru\d+\.head1(\.pw)?|mono\.conv[012]|mutual\.(stereo|mono)0|dem\.conv0)$")
EMA = 0.99


class FakeQuant:
    """Per-layer state: running output range; applies weight and output fake quantisation."""

    def __init__(self, name: str):
        self.relu = bool(RELU_LAYERS.match(name))
        self.lo = None
        self.hi = None

    def weight(self, w: torch.Tensor) -> torch.Tensor:
        flat = w.detach().reshape(w.shape[0], -1).abs().amax(1)
        scale = torch.where(flat > 0, flat / 127.0, torch.ones_like(flat)).float()
        zero = torch.zeros_like(scale, dtype=torch.int32)
        return torch.fake_quantize_per_channel_affine(w, scale, zero, 0, -127, 127)

    def output(self, y: torch.Tensor, training: bool) -> torch.Tensor:
        lo = 0.0 if self.relu else min(0.0, y.detach().min().item())
        hi = max(0.0, y.detach().max().item())
        if self.hi is None:
            self.lo, self.hi = lo, hi
        elif training:
            self.lo = EMA * self.lo + (1 - EMA) * lo
            self.hi = EMA * self.hi + (1 - EMA) * hi
        span = max(self.hi - self.lo, 1e-3)
        scale = span / 255.0
        zp = int(round(-128 - self.lo / scale))
        zp = max(-128, min(127, zp))
        return torch.fake_quantize_per_tensor_affine(y, scale, zp, -128, 127)


def enable_fake_quant(model: URSStereo):
    for name in model.net.order:
        mod = model.net.layers[name.replace(".", "__")]
        mod.fq = FakeQuant(name)

    def forward(self: ConvBN, x):
        fq = getattr(self, "fq", None)
        if fq is None:
            return ConvBN._plain_forward(self, x)
        conv = self.conv
        w = fq.weight(conv.weight)
        if isinstance(conv, torch.nn.Conv3d):
            y = torch.nn.functional.conv3d(x, w, conv.bias, conv.stride, conv.padding, 1, conv.groups)
        else:
            y = torch.nn.functional.conv2d(x, w, conv.bias, conv.stride, conv.padding, 1, conv.groups)
        return fq.output(y, self.training)

    if not hasattr(ConvBN, "_plain_forward"):
        ConvBN._plain_forward = ConvBN.forward
    ConvBN.forward = forward


def identity_bn_state(cfg: dict, plain: URSStereo, zero_unc: bool) -> dict:
    """The plain weights in the BatchNorm layout (identity BatchNorm): what export.py reads."""
    bn_model = URSStereo(cfg, zero_unc=zero_unc)
    sd = fold_state_dict(plain)
    with torch.no_grad():
        for name in bn_model.net.order:
            m = bn_model.net.layers[name.replace(".", "__")]
            m.conv.weight.copy_(sd[f"{name}.weight"])
            m.conv.bias.copy_(sd[f"{name}.bias"])
            if m.bn is not None:
                m.bn.weight.fill_(1.0)
                m.bn.bias.zero_()
                m.bn.running_mean.zero_()
                m.bn.running_var.fill_(1.0 - m.bn.eps)
    return bn_model.state_dict()


def load_plain(ckpt_path: str, device):
    ck = torch.load(ckpt_path, map_location=device, weights_only=False)
    cfg = ck["config"]
    bn_model = URSStereo(cfg, zero_unc=ck.get("zero_unc", False))
    bn_model.load_state_dict(ck["model"])
    model = plain_model(cfg, fold_state_dict(bn_model)).to(device)
    model.zero_unc = ck.get("zero_unc", False)
    return model, cfg, ck


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--init", help="run to start from (train/runs/INIT/ckpt.pt)")
    ap.add_argument("--name", required=True)
    ap.add_argument("--minutes", type=float, default=35.0)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--wd", type=float, default=1e-4)
    ap.add_argument("--pool", type=int, default=256)
    ap.add_argument("--fresh", type=int, default=1)
    ap.add_argument("--ckpt-every", type=int, default=100)
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--val-pairs", type=int, default=16)
    ap.add_argument("--input-noise", type=int, default=1, help="± grey levels of uniform input noise")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    device = torch.device("cpu")
    run_dir = os.path.join(HERE, "runs", args.name)
    os.makedirs(run_dir, exist_ok=True)
    ckpt_path = os.path.join(run_dir, "ckpt.pt")
    if args.resume and os.path.exists(ckpt_path):
        model, cfg, ck = load_plain(ckpt_path, device)
        step, elapsed = ck["step"], ck["elapsed"]
        init_step = ck["init_step"]
        print(f"resumed {ckpt_path} at QAT step {step - init_step}")
    else:
        if not args.init:
            sys.exit("qat.py: --init RUN is needed for a new QAT run")
        model, cfg, ck = load_plain(os.path.join(HERE, "runs", args.init, "ckpt.pt"), device)
        step, elapsed, init_step = ck["step"], 0.0, ck["step"]
    enable_fake_quant(model)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.wd)
    rng = np.random.default_rng(args.seed + 1000 * step)
    noise_rng = torch.Generator().manual_seed(args.seed + step)
    with open(os.path.join(run_dir, "args.json"), "w") as f:
        json.dump(vars(args), f, indent=1)

    pool = ScenePool(rng, args.pool, args.width, args.height, cfg["dmax"], args.fresh)
    pool.size = min(args.pool, 64)
    pool.fill()
    pool.size = args.pool
    val = val_set(args.val_pairs, args.width, args.height, cfg["dmax"])
    # Warm the output ranges before the first update.
    with torch.no_grad():
        model.train()
        l, r, _ = pool.batch(args.batch)
        model(normalise(l), normalise(r))
    start = evaluate(model, val, device)
    print(f"start (fake-quantised): val EPE {start['val_epe']:.3f} px, D1 {start['val_d1'] * 100:.1f}%", flush=True)

    log_path = os.path.join(run_dir, "log.csv")
    fields = (["step", "elapsed_s", "lr", "total", "stereo", "offset", "unc", "mono"]
              + [f"l1.{k}" for k, _ in sequence(cfg)] + ["val_epe", "val_d1", "val_unc_corr"])
    new_log = not os.path.exists(log_path) or not args.resume
    logf = open(log_path, "w" if new_log else "a", newline="")
    log = csv.DictWriter(logf, fieldnames=fields, extrasaction="ignore")
    if new_log:
        log.writeheader()

    def checkpoint():
        save(ckpt_path, {"model": identity_bn_state(cfg, model, model.zero_unc), "step": step,
                         "init_step": init_step, "elapsed": elapsed, "config": cfg,
                         "zero_unc": model.zero_unc, "name": args.name, "args": vars(args),
                         "qat_from": args.init})

    budget = args.minutes * 60.0
    bar = tqdm(total=int(budget), initial=int(min(elapsed, budget)), unit="s", mininterval=10,
               desc=args.name, dynamic_ncols=True)
    model.train()
    tic = time.time()
    while elapsed < budget:
        lr = lr_at(elapsed / budget, args.lr, warm=0.02)
        for g in opt.param_groups:
            g["lr"] = lr
        pool.refresh()
        l, r, d = pool.batch(args.batch)
        if args.input_noise > 0:
            k = args.input_noise
            l = (l.int() + torch.randint(-k, k + 1, l.shape, generator=noise_rng)).clamp(0, 255)
            r = (r.int() + torch.randint(-k, k + 1, r.shape, generator=noise_rng)).clamp(0, 255)
        terms = train_step(model, opt, normalise(l), normalise(r), d, cfg)
        step += 1
        now = time.time()
        elapsed += now - tic
        tic = now
        bar.update(int(min(elapsed, budget)) - bar.n)
        row = {k: float(v) for k, v in terms.items()}
        row.update(step=step, elapsed_s=round(elapsed, 1), lr=lr)
        if (step - init_step) % args.val_every == 0:
            row.update(evaluate(model, val, device))
            tic = time.time()
            bar.write(f"QAT step {step - init_step}: val EPE {row['val_epe']:.3f} px, D1 {row['val_d1'] * 100:.1f}%")
        log.writerow(row)
        logf.flush()
        if (step - init_step) % args.ckpt_every == 0:
            checkpoint()
    checkpoint()
    final = evaluate(model, val, device)
    bar.close()
    print(f"done: {step - init_step} QAT steps, {elapsed / 60:.1f} min; fake-quantised val EPE "
          f"{final['val_epe']:.3f} px, D1 {final['val_d1'] * 100:.1f}%; checkpoint {ckpt_path}")
    with open(os.path.join(run_dir, "final.json"), "w") as f:
        json.dump({"step": step, "qat_steps": step - init_step, "elapsed_s": elapsed, **final}, f, indent=1)


if __name__ == "__main__":
    main()
