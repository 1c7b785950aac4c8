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
from data import make_pair, texture_bank  # noqa: E402
from urs_model import URSStereo, default_config, SCALES  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
GAMMA = 0.9       # sequence-loss decay
BETA = 1.0        # U_gt = 1 - exp(-BETA * |D_pred - D_gt|), error in pixels of the scale
W_UNC = 1.0       # uncertainty BCE (per scale)
W_OFF = 0.5       # D_center supervision (per scale)
W_MONO = 0.3      # aligned mono (and mutual mono) supervision
W_MATCH = 0.5     # matching loss on the 1/8 and 1/4 local volumes (features' own gradient)
SAT = 6.0         # |gate pre-activation| above which sigmoid/tanh pass < 1 % of the gradient
GATE_MARGIN = 4.0  # hinge of the gate penalty (recipe v2): no cost inside ±4
W_GATE = 1.0      # weight of mean(relu(|pre| - GATE_MARGIN)^2) over every gate (recipe v2)


def normalise(u8: torch.Tensor) -> torch.Tensor:
    return (u8.float() - 128.0) / 128.0


# ---------------------------------------------------------------------------------------
# data: a pool of rendered scenes, partly refreshed every step, with flips
# ---------------------------------------------------------------------------------------

def flipped(rng, l, r, dl, dr):
    """Random mirror (flip horizontally and swap the views: the right view's GT becomes the
    left's) and vertical flip (rows stay epipolar); contiguous (left, right, left GT)."""
    if rng.random() < 0.5:
        l, r, dl = r[:, ::-1], l[:, ::-1], dr[:, ::-1]
    if rng.random() < 0.5:
        l, r, dl = l[::-1], r[::-1], dl[::-1]
    return np.ascontiguousarray(l), np.ascontiguousarray(r), np.ascontiguousarray(dl)


class ScenePool:
    def __init__(self, rng, size, W, H, dmax, fresh_per_step):
        self.rng, self.W, self.H, self.dmax = rng, W, H, dmax
        self.size, self.fresh = size, fresh_per_step
        self.credit = 0.0  # fractional rates: one new scene every 1/fresh steps
        self.items = []
        self.next = 0

    def _new(self):
        return make_pair(self.rng, self.W, self.H, self.dmax, right_gt=True)

    def fill(self):
        while len(self.items) < self.size:
            self.items.append(self._new())

    def refresh(self):
        self.credit += self.fresh
        while self.credit >= 1.0:
            self.credit -= 1.0
            if len(self.items) < self.size:
                self.items.append(self._new())
            else:
                self.items[self.next] = self._new()
                self.next = (self.next + 1) % self.size

    def batch(self, n):
        idx = self.rng.integers(0, len(self.items), n)
        ls, rs, ds = [], [], []
        for i in idx:
            l, r, dl = flipped(self.rng, *self.items[i])
            ls.append(l)
            rs.append(r)
            ds.append(dl)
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
    return masked_mean((pred - gt).abs(), valid)


def masked_mean(err, valid):
    return (err * valid).sum() / valid.sum().clamp(min=1.0)


def sequence(cfg):
    """(name, scale) of every supervised disparity, in pipeline order; disp.full last."""
    seq = [("d16.init", 16)] + [(f"d16.iter{i + 1}", 16) for i in range(cfg["stages"][0]["iters"])]
    seq += [(f"d8.iter{i + 1}", 8) for i in range(cfg["stages"][1]["iters"])]
    seq += [(f"d4.iter{i + 1}", 4) for i in range(cfg["stages"][2]["iters"])]
    seq += [(f"mutual.stereo{t + 1}", 4) for t in range(cfg["mutual_iters"])]
    seq += [("disp.full", 1)]
    return seq


def scale_gt(gt, valid, s):
    """GT at scale s (mean over each s×s cell, in pixels of the scale) and where it is
    meaningful: the cell is fully valid and flat to within one pixel of the scale (no edge)."""
    if s == 1:
        return gt, valid
    n = F.avg_pool2d(valid, s)
    g = F.avg_pool2d(gt * valid, s) / n.clamp(min=1e-6)
    spread = F.max_pool2d(gt * valid, s) + F.max_pool2d(-gt * valid - (1 - valid) * 1e4, s)
    ok = ((n > 0.999) & (spread < s)).float()
    return g / s, ok


def match_loss(lv, center, gt, valid, s, p, tau):
    """Soft-argmax of the local volume (mean over groups, a learnt temperature) against the
    GT's position in the window; pixels whose GT lies outside the window are left out."""
    g, ok = scale_gt(gt, valid, s)
    r, delta = p["radius"], p["delta"]
    kstar = (g - center) / delta + r
    ok = ok * ((kstar >= 0) & (kstar <= 2 * r)).float()
    logits = lv.mean(1) * tau.exp()
    prob = torch.softmax(logits, dim=1)
    k = torch.arange(2 * r + 1, dtype=lv.dtype, device=lv.device).view(1, -1, 1, 1)
    kexp = (prob * k).sum(1, keepdim=True)
    return ((kexp - kstar).abs() * ok).sum() / ok.sum().clamp(min=1.0)


def compute_loss(out, gt, cfg, zero_unc=False, match_tau=None, robust_refine=0.0):
    """`robust_refine` > 0: the mutual and DEM outputs' L1 truncated at that many px (they
    exist to correct small errors and edges; a gross mismatch they cannot fix would otherwise
    dominate their gradient, while bad-2 counts pixels). The logged `l1.*` stay plain L1."""
    dmax = cfg["dmax"]
    valid = ((gt >= 0) & (gt < dmax)).float()
    terms = {}
    seq = sequence(cfg)
    N = len(seq)
    ls = 0.0
    for i, (k, s) in enumerate(seq, start=1):
        err = (full_res(out[k], s) - gt).abs()
        li = masked_mean(err, valid)
        terms[f"l1.{k}"] = li.detach()
        if robust_refine > 0 and k.startswith(("mutual.stereo", "disp.full")):
            li = masked_mean(err.clamp(max=robust_refine), valid)
        ls = ls + GAMMA ** (N - i) * li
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
    if "_lv8" in out and match_tau is not None:
        lmatch = 0.0
        for si, s in ((1, 8), (2, 4)):
            lmatch = lmatch + match_loss(out[f"_lv{s}"], out[f"d{s}.center"].detach(), gt, valid,
                                         s, cfg["stages"][si], match_tau)
        terms["match"] = lmatch.detach()
        total = total + W_MATCH * lmatch
    gate_keys = [k for k in out if k.startswith("_gate")]
    for k in gate_keys:
        s = k[5:].split(".")[0]
        sat = (out[k].detach().abs() > SAT).float().mean()
        terms[f"sat{s}"] = terms.get(f"sat{s}", 0.0) + sat / cfg["stages"][SCALES.index(int(s))]["iters"]
    if gate_keys and match_tau is not None:
        lg = sum(F.relu(out[k].abs() - GATE_MARGIN).pow(2).mean() for k in gate_keys) / len(gate_keys)
        terms["gate"] = lg.detach()
        total = total + W_GATE * lg
    terms["total"] = total.detach()
    return total, terms


def ause_rel(unc, err, steps=20):
    """Sparsification AUSE of EPE relative to a random order's (0 = oracle, 1 = random):
    remove the most uncertain (resp. most wrong) pixels in `steps` fractions; the area
    between the uncertainty's curve and the oracle's over that between random and oracle."""
    n = err.numel()
    by_u = err[torch.argsort(unc, descending=True)]
    by_e = torch.sort(err, descending=True).values
    fr = [int(round(n * i / steps)) for i in range(steps)]
    cu = torch.tensor([by_u[f:].mean().item() for f in fr])
    ce = torch.tensor([by_e[f:].mean().item() for f in fr])
    rand = err.mean().item()
    denom = (rand - ce).sum().item()
    return float((cu - ce).sum().item() / denom) if denom > 0 else float("nan")


def stage_outputs(cfg):
    """(name, scale) of every disparity stage output, in pipeline order (for validation)."""
    names = [("d16.init", 16)] + [(f"d16.iter{i + 1}", 16) for i in range(cfg["stages"][0]["iters"])]
    for si, s in ((1, 8), (2, 4)):
        names += [(f"d{s}.pred", s), (f"d{s}.center", s)]
        names += [(f"d{s}.iter{i + 1}", s) for i in range(cfg["stages"][si]["iters"])]
    names += [("mono.aligned", 4)]
    names += [(f"mutual.stereo{t + 1}", 4) for t in range(cfg["mutual_iters"])]
    return names + [("disp.full", 1)]


@torch.no_grad()
def evaluate(model, val, device, bs=4, mask_dmax=None):
    """Validation EPE / D1 of disp.full, corr(U, error), and the bad-2 of every stage output
    up-sampled to full resolution (`val.<stage>`: does each stage improve on its input?).
    `mask_dmax` (default: the model's Dmax) bounds the GT pixels scored, so models with
    different Dmax can be compared on the same pixels."""
    was_training = model.training
    model.eval()
    l, r, d = val
    epe, d1, n, unc_corr = 0.0, 0.0, 0.0, []
    stages = stage_outputs(model.cfg)
    bad2 = {k: 0.0 for k, _ in stages}
    ause = []
    for i in range(0, l.shape[0], bs):
        out = model(normalise(l[i:i + bs]).to(device), normalise(r[i:i + bs]).to(device))
        gt = d[i:i + bs].to(device)
        valid = (gt >= 0) & (gt < (mask_dmax or model.cfg["dmax"]))
        e = (out["disp.full"] - gt).abs()[valid]
        epe += e.sum().item()
        d1 += (e > 3.0).float().sum().item()
        n += valid.sum().item()
        for k, s in stages:
            bad2[k] += ((full_res(out[k], s) - gt).abs()[valid] > 2.0).float().sum().item()
        ue = out["unc.full"][valid]
        if ue.numel() > 2 and ue.std() > 0:
            unc_corr.append(torch.corrcoef(torch.stack([ue, e]))[0, 1].item())
        for j in range(gt.shape[0]):
            vj = valid[j]
            if vj.sum() > 100:
                ause.append(ause_rel(out["unc.full"][j][vj], (out["disp.full"][j] - gt[j]).abs()[vj]))
    model.train(was_training)
    res = {"val_epe": epe / max(n, 1), "val_d1": d1 / max(n, 1),
           "val_unc_corr": float(np.mean(unc_corr)) if unc_corr else float("nan"),
           "val_ause_rel": float(np.mean(ause)) if ause else float("nan")}
    res.update({f"val.{k}": 100.0 * v / max(n, 1) for k, v in bad2.items()})
    return res


def train_step(model, opt, l, r, d, cfg, match_tau=None, robust_refine=0.0):
    """One optimiser step on a normalised batch; returns the loss terms."""
    out = model(l, r, aux=True)
    loss, terms = compute_loss(out, d, cfg, model.zero_unc, match_tau, robust_refine)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    params = [q for g in opt.param_groups for q in g["params"]]
    terms["gnorm"] = torch.nn.utils.clip_grad_norm_(params, 1.0).detach()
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


class ShardPool:
    """Pairs from the pre-rendered shards of make_cache.py: `keep` shards in memory, one
    replaced every `swap_every` batches (new shards written meanwhile are picked up).
    Crops with scale jitter, flips, and per-view photometric augmentation happen per batch."""

    def __init__(self, rng, cache, W, H, dmax, keep=48, swap_every=20):
        self.rng, self.dir, self.W, self.H, self.dmax = rng, cache, W, H, dmax
        self.keep, self.swap_every, self.calls = keep, swap_every, 0
        self.loaded = {}
        files = self.files()
        if not files:
            raise SystemExit(f"no shards in {cache} (run train/make_cache.py)")
        for f in self.rng.permutation(files)[:keep]:
            self.load(f)

    def files(self):
        return sorted(f for f in os.listdir(self.dir) if f.startswith("shard_") and f.endswith(".npz")
                      and not f.endswith(".tmp.npz"))

    def load(self, f):
        with np.load(os.path.join(self.dir, f)) as z:
            self.loaded[f] = (z["left"], z["right"], z["disp"], z["disp_r"])

    def swap(self):
        files = [f for f in self.files() if f not in self.loaded]
        if not files:
            return
        if len(self.loaded) >= self.keep:
            del self.loaded[list(self.loaded)[int(self.rng.integers(0, len(self.loaded)))]]
        self.load(files[int(self.rng.integers(0, len(files)))])

    def batch(self, n):
        self.calls += 1
        if self.calls % self.swap_every == 0:
            self.swap()
        keys = list(self.loaded)
        # scale jitter: one factor per batch, crop (H/f, W/f) then resize to (H, W)
        l0, _, _, _ = self.loaded[keys[0]]
        Hs, Ws = l0.shape[1:]
        fmin = max(self.H / Hs, self.W / Ws, 0.0)
        f = float(self.rng.uniform(max(fmin, 0.8), 1.0)) if self.rng.random() < 0.5 else 1.0
        ch, cw = min(Hs, int(round(self.H / f))), min(Ws, int(round(self.W / f)))
        ls, rs, ds = [], [], []
        for _ in range(n):
            L, R, D, Dr = self.loaded[keys[int(self.rng.integers(0, len(keys)))]]
            k = int(self.rng.integers(0, L.shape[0]))
            y = int(self.rng.integers(0, Hs - ch + 1))
            x = int(self.rng.integers(0, Ws - cw + 1))
            l, r = L[k, y:y + ch, x:x + cw], R[k, y:y + ch, x:x + cw]
            l, r, dl = flipped(self.rng, l, r, D[k, y:y + ch, x:x + cw], Dr[k, y:y + ch, x:x + cw])
            ls.append(l)
            rs.append(r)
            ds.append(dl)
        l = torch.from_numpy(np.stack(ls))[:, None].float()
        r = torch.from_numpy(np.stack(rs))[:, None].float()
        d = torch.from_numpy(np.stack(ds).astype(np.float32))[:, None] / 64.0
        if (ch, cw) != (self.H, self.W):
            l = F.interpolate(l, size=(self.H, self.W), mode="bilinear", align_corners=False)
            r = F.interpolate(r, size=(self.H, self.W), mode="bilinear", align_corners=False)
            d = F.interpolate(d, size=(self.H, self.W), mode="nearest") * (self.W / cw)
        l, r = augment_view(self.rng, l), augment_view(self.rng, r)
        r = occlude(self.rng, r)
        return l.round().clamp(0, 255), r.round().clamp(0, 255), d


def augment_view(rng, x):
    """Per-view, per-image photometric change: gain, gamma, blur, noise, coarse quantisation."""
    B = x.shape[0]
    out = []
    for b in range(B):
        v = x[b:b + 1] / 255.0
        v = v.clamp(0, 1) ** float(np.exp(rng.uniform(-0.2, 0.2))) * float(rng.uniform(0.85, 1.15))
        if rng.random() < 0.2:
            v = F.avg_pool2d(F.pad(v, (1, 1, 1, 1), mode="replicate"), 3, 1)
        v = v + float(rng.uniform(0, 3.0)) / 255.0 * torch.randn_like(v)
        if rng.random() < 0.1:  # coarse quantisation (cheap sensors, compressed video)
            q = float(rng.choice([8.0, 16.0, 32.0]))
            v = torch.round(v * 255.0 / q) * q / 255.0
        out.append(v * 255.0)
    return torch.cat(out, 0)


def occlude(rng, r):
    """An occluder in the right view only (the left pixels behind it have no match), filled
    with its mean grey: teaches the net what an unmatched region looks like."""
    for b in range(r.shape[0]):
        if rng.random() < 0.3:
            H, W = r.shape[2:]
            h, w = int(rng.integers(8, H // 3)), int(rng.integers(8, W // 4))
            y, x = int(rng.integers(0, H - h)), int(rng.integers(0, W - w))
            r[b, :, y:y + h, x:x + w] = r[b, :, y:y + h, x:x + w].mean()
    return r


def module_of(name):
    """`net.layers.gru4__convz__dw.weight` -> `gru4`: the network part a parameter belongs to."""
    return name.split(".")[2].split("__")[0]


def freeze_except(model, only):
    """Heads-only training: parameters outside the `only` modules stop requiring grad (autograd
    then records nothing of the frozen forward), and their BatchNorm keeps its statistics."""
    if not only:
        return
    for name, p in model.named_parameters():
        p.requires_grad_(module_of(name) in only)


def train_mode(model, only):
    model.train()
    if only:
        for name, m in model.named_modules():
            if name.count(".") == 2 and module_of(name) not in only:
                m.eval()


def param_groups(model, lr, gru_mult):
    """The ConvGRUs and the disparity/offset heads (no normalisation, run several times a
    frame) learn at `gru_mult` × the rate of the BatchNorm'd parts."""
    slow, fast = [], []
    for name, p in model.named_parameters():
        if p.requires_grad:
            (slow if module_of(name).startswith(("gru", "ugrsm", "mutual", "dem")) else fast).append(p)
    return [{"params": fast, "lr_mult": 1.0}, {"params": slow, "lr_mult": gru_mult}]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", default="tiny0")
    ap.add_argument("--config", help="config JSON file (default: the Rust DEFAULT)")
    ap.add_argument("--dmax", type=int, default=0, help="override the config's Dmax")
    ap.add_argument("--minutes", type=float, default=75.0, help="stop this invocation after this many minutes")
    ap.add_argument("--total-steps", type=int, default=0,
                    help="steps of the whole campaign: the lr schedule is planned on them, so a "
                         "resume continues the curve (0: the old time-budget schedule)")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--gru-lr-mult", type=float, default=1.0,
                    help="lr multiplier of the GRUs and heads (recipe v2: 0.25)")
    ap.add_argument("--wd", type=float, default=1e-4)
    ap.add_argument("--match", action="store_true",
                    help="recipe v2: matching loss on the local volumes and the gate-saturation penalty")
    ap.add_argument("--cache", help="shard directory of make_cache.py (default: render on the fly)")
    ap.add_argument("--pool", type=int, default=256, help="rendered scenes kept in memory (no --cache)")
    ap.add_argument("--fresh", type=float, default=1.0,
                    help="new scenes rendered per step, may be fractional (no --cache); with --pool P "
                         "each scene is drawn about P/fresh * batch/P = batch/fresh times")
    ap.add_argument("--ckpt-every", type=int, default=100)
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--val-pairs", type=int, default=16)
    ap.add_argument("--zero-unc", action="store_true", help="ablation: force U = 0")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--train-only", default="",
                    help="comma list of modules to train (e.g. mutual,dem); the rest is frozen, "
                         "its BatchNorm in eval mode")
    ap.add_argument("--robust-refine", type=float, default=0.0,
                    help="truncate the L1 of the mutual and DEM outputs at this many px (0: off)")
    ap.add_argument("--init", help="start from this checkpoint's weights (new optimiser and step count)")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many steps (0 = no limit)")
    ap.add_argument("--ref-batch", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--run-root", default=os.path.join(HERE, "runs"))
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available()
                          else ("cpu" if args.device == "auto" else args.device))
    assert args.width % 16 == 0 and args.height % 16 == 0
    run_dir = os.path.join(args.run_root, args.name)
    os.makedirs(run_dir, exist_ok=True)
    ckpt_path = os.path.join(run_dir, "ckpt.pt")

    cfg = default_config()
    if args.config:
        with open(args.config) as f:
            cfg = json.load(f)
    if args.dmax:
        cfg["dmax"] = args.dmax
    torch.manual_seed(args.seed)
    step, elapsed = 0, 0.0
    rng = np.random.default_rng(args.seed)
    ck = None
    if args.resume and os.path.exists(ckpt_path):
        ck = torch.load(ckpt_path, map_location=device, weights_only=False)
        cfg = ck["config"]
        step, elapsed = ck["step"], ck["elapsed"]
        rng = np.random.default_rng(args.seed + 1000 * step + 1)  # fresh data stream
        for k in ("total_steps", "gru_lr_mult", "match", "lr", "ref_batch"):  # the campaign's plan stays
            if k in ck.get("args", {}):
                setattr(args, k, ck["args"][k])
    if not getattr(args, "ref_batch", 0):
        args.ref_batch = ck["args"]["batch"] if ck else args.batch
    # the schedule runs on samples seen, so a resume with another batch (a GPU) continues it
    samples = ck.get("samples", step * args.ref_batch) if ck else 0
    lr_scale = min(1.5, math.sqrt(args.batch / args.ref_batch))  # GRUs saturate at higher rates
    model = URSStereo(cfg, zero_unc=ck.get("zero_unc", args.zero_unc) if ck else args.zero_unc).to(device)
    model.track_gates = True
    tau = torch.nn.Parameter(torch.tensor(1.5, device=device))  # log-temperature of the matching loss
    if ck:
        args.robust_refine = float(ck["args"].get("robust_refine", 0.0))  # the run's plan stays
    only = set(filter(None, (ck["args"].get("train_only", "") if ck else args.train_only).split(",")))
    args.train_only = ",".join(sorted(only))
    freeze_except(model, only)
    groups = param_groups(model, args.lr, args.gru_lr_mult) + [{"params": [tau], "lr_mult": 1.0, "weight_decay": 0.0}]
    opt = torch.optim.AdamW(groups, lr=args.lr, weight_decay=args.wd)
    if ck is not None:
        model.load_state_dict(ck["model"])
        if "tau" in ck:
            tau.data.fill_(float(ck["tau"]))
        opt.load_state_dict(ck["opt"])
        print(f"resumed {ckpt_path} at step {step} ({elapsed / 60:.1f} min)")
    elif args.init:
        ini = torch.load(args.init, map_location=device, weights_only=False)
        model.load_state_dict(ini["model"])
        print(f"initialised from {args.init} (step {ini['step']})")
    with open(os.path.join(run_dir, "config.json"), "w") as f:
        json.dump(cfg, f, indent=1)
    with open(os.path.join(run_dir, "args.json"), "w") as f:
        json.dump(vars(args), f, indent=1)

    t0 = time.time()
    if args.cache:
        pool = ShardPool(rng, args.cache, args.width, args.height, cfg["dmax"])
        print(f"device {device}; {len(pool.loaded)} shards of {args.cache} in memory", flush=True)
    else:
        pool = ScenePool(rng, args.pool, args.width, args.height, cfg["dmax"], args.fresh)
        print(f"device {device}; rendering {min(args.pool, 64)} scenes to start the pool ...", flush=True)
        pool.size = min(args.pool, 64)
        pool.fill()
        pool.size = args.pool
    val = val_set(args.val_pairs, args.width, args.height, cfg["dmax"])
    print(f"ready in {time.time() - t0:.1f}s", flush=True)

    log_path = os.path.join(run_dir, "log.csv")
    fields = (["step", "samples", "elapsed_s", "lr", "total", "stereo", "offset", "unc", "mono", "match", "gate",
               "sat16", "sat8", "sat4", "gnorm", "samples_per_s"]
              + [f"l1.{k}" for k, _ in sequence(cfg)] + ["val_epe", "val_d1", "val_unc_corr", "val_ause_rel"]
              + [f"val.{k}" for k, _ in stage_outputs(cfg)])
    new_log = not os.path.exists(log_path) or not args.resume
    if not new_log:
        # rows logged after the checkpoint (the run was stopped between two) are dropped, so
        # the resumed run does not log those steps twice; a log of an older trainer is
        # rewritten under the current columns
        with open(log_path, newline="") as f:
            old = csv.DictReader(f)
            rows = list(old)
            kept = [r for r in rows if int(r["step"]) <= step]
            if old.fieldnames != fields or len(kept) != len(rows):
                rows = kept
                fields += [k for k in (old.fieldnames or []) if k not in fields]
                with open(log_path + ".tmp", "w", newline="") as g:
                    w = csv.DictWriter(g, fieldnames=fields)
                    w.writeheader()
                    w.writerows(rows)
                os.replace(log_path + ".tmp", log_path)
    logf = open(log_path, "w" if new_log else "a", newline="")
    log = csv.DictWriter(logf, fieldnames=fields, extrasaction="ignore")
    if new_log:
        log.writeheader()

    budget = args.minutes * 60.0
    end_samples = args.total_steps * args.ref_batch
    stop_at = time.time() + budget
    bar = tqdm(total=end_samples // args.batch if args.total_steps else None,
               initial=samples // args.batch, unit="step", mininterval=10,
               desc=args.name, dynamic_ncols=True)
    train_mode(model, only)
    avg = None
    tic = time.time()
    rate = None

    # Recorded so an export can say what the run trained on: the in-loop renderer textures
    # surfaces with photographs only when fetch_textures.py's bank exists (a cache run always).
    photo_textures = bool(args.cache) or texture_bank() is not None

    def checkpoint():
        save(ckpt_path, {"model": model.state_dict(), "opt": opt.state_dict(), "step": step,
                         "photo_textures": photo_textures,
                         "elapsed": elapsed, "config": cfg, "zero_unc": model.zero_unc,
                         "name": args.name, "args": vars(args), "tau": float(tau.detach()),
                         "samples": samples})

    while time.time() < stop_at and (args.max_steps == 0 or step < args.max_steps) \
            and (args.total_steps == 0 or samples < end_samples):
        frac = samples / end_samples if args.total_steps else elapsed / budget
        lr = lr_at(frac, args.lr * lr_scale, warm=0.02 if args.total_steps else 0.05)
        for g in opt.param_groups:
            g["lr"] = lr * g["lr_mult"]
        if not args.cache:
            pool.refresh()
        l, r, d = pool.batch(args.batch)
        l, r, d = normalise(l).to(device), normalise(r).to(device), d.to(device)
        terms = train_step(model, opt, l, r, d, cfg, tau if args.match else None, args.robust_refine)
        step += 1
        samples += args.batch
        now = time.time()
        dt = now - tic
        elapsed += dt
        tic = now
        rate = args.batch / dt if rate is None else 0.98 * rate + 0.02 * args.batch / dt
        bar.update(1)
        row = {k: float(v) for k, v in terms.items()}
        avg = row["total"] if avg is None else 0.95 * avg + 0.05 * row["total"]
        row.update(step=step, samples=samples, elapsed_s=round(elapsed, 1), lr=lr, samples_per_s=round(rate, 3))
        if step % args.val_every == 0:
            row.update(evaluate(model, val, device))
            train_mode(model, only)
            tic = time.time()  # validation time does not count against the budget
            bar.write(f"step {step}: val EPE {row['val_epe']:.3f} px, D1 {row['val_d1'] * 100:.1f}%, "
                      f"corr(U, err) {row['val_unc_corr']:.2f}")
        log.writerow(row)
        logf.flush()
        bar.set_postfix(loss=f"{avg:.3f}", full=f"{row['l1.disp.full']:.2f}", lr=f"{lr:.1e}",
                        sat8=f"{row.get('sat8', 0):.2f}")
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
