"""Train URS-Tiny on procedural stereo pairs (data.py). See docs/training.md.

    train/.venv/bin/python train/train.py --name tiny0 --minutes 75
    train/.venv/bin/python train/train.py --name tiny0 --minutes 150 --resume

Never trains or validates on ../shared/data/stereo (evaluation only): validation uses freshly
generated procedural pairs with a fixed seed.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from data import make_pair  # noqa: E402
from urs_model import URSStereo, default_config, SCALES  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
GAMMA = 0.9       # sequence-loss decay
BETA = 1.0        # U_gt = 1 - exp(-BETA * |D_pred - D_gt|), error in pixels of the scale
W_UNC = 1.0       # uncertainty BCE (per scale)
W_OFF = 0.5       # D_center supervision (per scale)
W_MONO = 0.3      # aligned mono (and mutual mono) supervision


def normalise(u8: torch.Tensor) -> torch.Tensor:
    return (u8.float() - 128.0) / 128.0


# ---------------------------------------------------------------------------------------
# data: a pool of rendered scenes, partly refreshed every step, with flips
# ---------------------------------------------------------------------------------------

class ScenePool:
    def __init__(self, rng, size, W, H, dmax, fresh_per_step):
        self.rng, self.W, self.H, self.dmax = rng, W, H, dmax
        self.size, self.fresh = size, fresh_per_step
        self.items = []
        self.next = 0

    def _new(self):
        return make_pair(self.rng, self.W, self.H, self.dmax, right_gt=True)

    def fill(self):
        while len(self.items) < self.size:
            self.items.append(self._new())

    def refresh(self):
        for _ in range(self.fresh):
            if len(self.items) < self.size:
                self.items.append(self._new())
            else:
                self.items[self.next] = self._new()
                self.next = (self.next + 1) % self.size

    def batch(self, n):
        idx = self.rng.integers(0, len(self.items), n)
        ls, rs, ds = [], [], []
        for i in idx:
            l, r, dl, dr = self.items[i]
            if self.rng.random() < 0.5:  # mirror: flip horizontally and swap views
                l, r, dl = r[:, ::-1], l[:, ::-1], dr[:, ::-1]
            if self.rng.random() < 0.5:  # vertical flip (rows stay epipolar)
                l, r, dl = l[::-1], r[::-1], dl[::-1]
            ls.append(np.ascontiguousarray(l))
            rs.append(np.ascontiguousarray(r))
            ds.append(np.ascontiguousarray(dl))
        return (torch.from_numpy(np.stack(ls))[:, None], torch.from_numpy(np.stack(rs))[:, None],
                torch.from_numpy(np.stack(ds))[:, None])


def val_set(n, W, H, dmax, seed=12345):
    rng = np.random.default_rng(seed)
    ls, rs, ds = zip(*(make_pair(rng, W, H, dmax) for _ in range(n)))
    return (torch.from_numpy(np.stack(ls))[:, None], torch.from_numpy(np.stack(rs))[:, None],
            torch.from_numpy(np.stack(ds))[:, None])


# ---------------------------------------------------------------------------------------
# losses
# ---------------------------------------------------------------------------------------

def full_res(d: torch.Tensor, s: int) -> torch.Tensor:
    if s == 1:
        return d
    return s * F.interpolate(d, scale_factor=s, mode="bilinear", align_corners=False)


def masked_l1(pred, gt, valid):
    return ((pred - gt).abs() * valid).sum() / valid.sum().clamp(min=1.0)


def sequence(cfg):
    """(name, scale) of every supervised disparity, in pipeline order; disp.full last."""
    seq = [("d16.init", 16)] + [(f"d16.iter{i + 1}", 16) for i in range(cfg["stages"][0]["iters"])]
    seq += [(f"d8.iter{i + 1}", 8) for i in range(cfg["stages"][1]["iters"])]
    seq += [(f"d4.iter{i + 1}", 4) for i in range(cfg["stages"][2]["iters"])]
    seq += [(f"mutual.stereo{t + 1}", 4) for t in range(cfg["mutual_iters"])]
    seq += [("disp.full", 1)]
    return seq


def compute_loss(out, gt, cfg, zero_unc=False):
    dmax = cfg["dmax"]
    valid = ((gt >= 0) & (gt < dmax)).float()
    terms = {}
    seq = sequence(cfg)
    N = len(seq)
    ls = 0.0
    for i, (k, s) in enumerate(seq, start=1):
        li = masked_l1(full_res(out[k], s), gt, valid)
        ls = ls + GAMMA ** (N - i) * li
        terms[f"l1.{k}"] = li.detach()
    terms["stereo"] = ls.detach()
    total = ls
    lo = 0.0
    lu = 0.0
    for s in (8, 4):
        lo = lo + masked_l1(full_res(out[f"d{s}.center"], s), gt, valid)
        if not zero_unc:
            err = (full_res(out[f"d{s}.pred"].detach(), s) - gt).abs() * valid
            err_s = F.avg_pool2d(err, s) / s
            vs = F.avg_pool2d(valid, s)
            u_gt = 1.0 - torch.exp(-BETA * err_s)
            bce = F.binary_cross_entropy_with_logits(out[f"_u{s}.logit"], u_gt, reduction="none")
            lu = lu + (bce * vs).sum() / vs.sum().clamp(min=1.0)
    terms["offset"] = lo.detach()
    total = total + W_OFF * lo
    if not zero_unc:
        terms["unc"] = lu.detach()
        total = total + W_UNC * lu
    lm = masked_l1(full_res(out["mono.aligned"], 4), gt, valid)
    for t in range(cfg["mutual_iters"]):
        lm = lm + masked_l1(full_res(out[f"mutual.mono{t + 1}"], 4), gt, valid)
    terms["mono"] = lm.detach()
    total = total + W_MONO * lm
    terms["total"] = total.detach()
    return total, terms


@torch.no_grad()
def evaluate(model, val, device, bs=4):
    model.eval()
    l, r, d = val
    epe, d1, n, unc_corr = 0.0, 0.0, 0.0, []
    for i in range(0, l.shape[0], bs):
        out = model(normalise(l[i:i + bs]).to(device), normalise(r[i:i + bs]).to(device))
        gt = d[i:i + bs].to(device)
        valid = (gt >= 0) & (gt < model.cfg["dmax"])
        e = (out["disp.full"] - gt).abs()[valid]
        epe += e.sum().item()
        d1 += (e > 3.0).float().sum().item()
        n += valid.sum().item()
        ue = out["unc.full"][valid]
        if ue.numel() > 2 and ue.std() > 0:
            unc_corr.append(torch.corrcoef(torch.stack([ue, e]))[0, 1].item())
    model.train()
    return {"val_epe": epe / max(n, 1), "val_d1": d1 / max(n, 1),
            "val_unc_corr": float(np.mean(unc_corr)) if unc_corr else float("nan")}


def train_step(model, opt, l, r, d, cfg):
    """One optimiser step on a normalised batch; returns the loss terms."""
    out = model(l, r, aux=True)
    loss, terms = compute_loss(out, d, cfg, model.zero_unc)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
    opt.step()
    return terms


def lr_at(frac, peak, warm=0.05):
    """One-cycle on the fraction of the time budget used: linear warm-up, cosine decay."""
    if frac < warm:
        return peak * (0.05 + 0.95 * frac / warm)
    p = min(1.0, (frac - warm) / (1 - warm))
    return peak * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * p)))


def save(path, obj):
    tmp = path + ".tmp"
    torch.save(obj, tmp)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", default="tiny0")
    ap.add_argument("--config", help="config JSON file (default: the Rust DEFAULT)")
    ap.add_argument("--minutes", type=float, default=75.0, help="total training-time budget")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--wd", type=float, default=1e-4)
    ap.add_argument("--pool", type=int, default=256, help="rendered scenes kept in memory")
    ap.add_argument("--fresh", type=int, default=1, help="new scenes rendered per step")
    ap.add_argument("--ckpt-every", type=int, default=100)
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--val-pairs", type=int, default=16)
    ap.add_argument("--zero-unc", action="store_true", help="ablation: force U = 0")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many steps (0 = no limit)")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available()
                          else ("cpu" if args.device == "auto" else args.device))
    assert args.width % 16 == 0 and args.height % 16 == 0
    run_dir = os.path.join(HERE, "runs", args.name)
    os.makedirs(run_dir, exist_ok=True)
    ckpt_path = os.path.join(run_dir, "ckpt.pt")

    cfg = default_config()
    if args.config:
        with open(args.config) as f:
            cfg = json.load(f)
    torch.manual_seed(args.seed)
    model = URSStereo(cfg, zero_unc=args.zero_unc).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.wd)
    step, elapsed = 0, 0.0
    rng = np.random.default_rng(args.seed)
    if args.resume and os.path.exists(ckpt_path):
        ck = torch.load(ckpt_path, map_location=device, weights_only=False)
        cfg = ck["config"]
        model = URSStereo(cfg, zero_unc=ck.get("zero_unc", args.zero_unc)).to(device)
        model.load_state_dict(ck["model"])
        opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.wd)
        opt.load_state_dict(ck["opt"])
        step, elapsed = ck["step"], ck["elapsed"]
        rng = np.random.default_rng(args.seed + 1000 * step + 1)  # fresh data stream
        print(f"resumed {ckpt_path} at step {step} ({elapsed / 60:.1f} min)")
    with open(os.path.join(run_dir, "config.json"), "w") as f:
        json.dump(cfg, f, indent=1)
    with open(os.path.join(run_dir, "args.json"), "w") as f:
        json.dump(vars(args), f, indent=1)

    pool = ScenePool(rng, args.pool, args.width, args.height, cfg["dmax"], args.fresh)
    t0 = time.time()
    print(f"device {device}; rendering {min(args.pool, 64)} scenes to start the pool ...", flush=True)
    pool.size = min(args.pool, 64)
    pool.fill()
    pool.size = args.pool
    val = val_set(args.val_pairs, args.width, args.height, cfg["dmax"])
    print(f"ready in {time.time() - t0:.1f}s", flush=True)

    log_path = os.path.join(run_dir, "log.csv")
    fields = (["step", "elapsed_s", "lr", "total", "stereo", "offset", "unc", "mono"]
              + [f"l1.{k}" for k, _ in sequence(cfg)] + ["val_epe", "val_d1", "val_unc_corr"])
    new_log = not os.path.exists(log_path) or not args.resume
    logf = open(log_path, "w" if new_log else "a", newline="")
    log = csv.DictWriter(logf, fieldnames=fields, extrasaction="ignore")
    if new_log:
        log.writeheader()

    budget = args.minutes * 60.0
    bar = tqdm(total=int(budget), initial=int(min(elapsed, budget)), unit="s", mininterval=5,
               desc=args.name, dynamic_ncols=True)
    model.train()
    avg = None
    tic = time.time()

    def checkpoint():
        save(ckpt_path, {"model": model.state_dict(), "opt": opt.state_dict(), "step": step,
                         "elapsed": elapsed, "config": cfg, "zero_unc": model.zero_unc,
                         "name": args.name, "args": vars(args)})

    while elapsed < budget and (args.max_steps == 0 or step < args.max_steps):
        lr = lr_at(elapsed / budget, args.lr)
        for g in opt.param_groups:
            g["lr"] = lr
        pool.refresh()
        l, r, d = pool.batch(args.batch)
        l, r, d = normalise(l).to(device), normalise(r).to(device), d.to(device)
        terms = train_step(model, opt, l, r, d, cfg)
        step += 1
        now = time.time()
        elapsed += now - tic
        tic = now
        bar.update(int(min(elapsed, budget)) - bar.n)
        row = {k: float(v) for k, v in terms.items()}
        avg = row["total"] if avg is None else 0.95 * avg + 0.05 * row["total"]
        row.update(step=step, elapsed_s=round(elapsed, 1), lr=lr)
        if step % args.val_every == 0:
            row.update(evaluate(model, val, device))
            tic = time.time()  # validation time does not count against the budget
            bar.write(f"step {step}: val EPE {row['val_epe']:.3f} px, D1 {row['val_d1'] * 100:.1f}%, "
                      f"corr(U, err) {row['val_unc_corr']:.2f}")
        log.writerow(row)
        logf.flush()
        bar.set_postfix(step=step, loss=f"{avg:.3f}", full=f"{row['l1.disp.full']:.2f}", lr=f"{lr:.1e}")
        if step % args.ckpt_every == 0:
            checkpoint()
    checkpoint()
    final = evaluate(model, val, device)
    bar.close()
    print(f"done: {step} steps, {elapsed / 60:.1f} min; val EPE {final['val_epe']:.3f} px, "
          f"D1 {final['val_d1'] * 100:.1f}%; checkpoint {ckpt_path}")
    with open(os.path.join(run_dir, "final.json"), "w") as f:
        json.dump({"step": step, "elapsed_s": elapsed, **final}, f, indent=1)


if __name__ == "__main__":
    main()
