"""URS-Tiny in PyTorch: a literal implementation of docs/NETWORK.md.

The module takes *normalised* images `x = (p - 128) / 128` as `[B, C, H, W]` float tensors
(H, W multiples of 16); gray conversion, padding and normalisation happen outside.

Training-time BatchNorm sits after the convolutions listed in `BN_LAYERS` (features, context,
1/16 regularisation, the hidden layer of the UGRSM / mono / mutual / DEM heads). It is folded
into the conv weight and bias by `fold_state_dict` (see export.py), so the exported
`state_dict` holds exactly the tensors of the Rust layer table (`{name}.weight`,
`{name}.bias`). The ConvGRUs carry no normalisation: their weights run several times per
frame and BatchNorm statistics would differ between iterations.
"""
from __future__ import annotations

import copy
import json
from typing import Dict, List, Optional

import torch
import torch.nn as nn
import torch.nn.functional as F

# ---------------------------------------------------------------------------------------
# Config (same JSON field names as the Rust `Config`)
# ---------------------------------------------------------------------------------------

DEFAULT_CONFIG: dict = {
    "c_in": 1,
    "dmax": 160,
    "stem": 16,
    "stages": [
        {"trunk": 48, "feat": 32, "groups": 8, "hidden": 32, "motion": 24, "motion_kernel": 3,
         "iters": 1, "separable": False, "lookup_radius": 2, "radius": 0, "delta": 1.0,
         "offset_max": 0.0},
        {"trunk": 32, "feat": 32, "groups": 4, "hidden": 32, "motion": 24, "motion_kernel": 3,
         "iters": 2, "separable": False, "lookup_radius": 2, "radius": 3, "delta": 1.0,
         "offset_max": 4.0},
        {"trunk": 24, "feat": 16, "groups": 4, "hidden": 16, "motion": 16, "motion_kernel": 1,
         "iters": 2, "separable": True, "lookup_radius": 2, "radius": 3, "delta": 1.0,
         "offset_max": 4.0},
    ],
    "reg3d": 8,
    "head": 16,
    "unc": 16,
    "mono": [16, 16, 8],
    "mutual": 16,
    "mutual_iters": 1,
    "conf_threshold": 0.5,
    "dem": 16,
}

SCALES = (16, 8, 4)


def default_config() -> dict:
    return copy.deepcopy(DEFAULT_CONFIG)


def config_json(cfg: dict) -> str:
    """Compact JSON with the Rust field order (the `urs_config` metadata)."""
    return json.dumps(cfg, separators=(",", ":"))


# Layers that carry a BatchNorm during training (folded at export).
def bn_layers(cfg: dict) -> List[str]:
    names = ["fnet.stem"]
    for s in ("4", "8", "16"):
        for part in ("down", "res"):
            names += [f"fnet.{part}{s}.dw", f"fnet.{part}{s}.pw"]
        names.append(f"fnet.head{s}")
    for i, s in enumerate(SCALES):
        names.append(f"cnet{s}.pw" if cfg["stages"][i]["separable"] else f"cnet{s}")
    names += ["reg16.conv0", "reg16.conv1", "ugrsm8.conv", "ugrsm4.conv",
              "mono.conv0", "mono.conv1", "mono.conv2", "dem.conv0"]
    if cfg["mutual_iters"] > 0:
        names += ["mutual.stereo0", "mutual.mono0"]
    return names


# ---------------------------------------------------------------------------------------
# Building blocks
# ---------------------------------------------------------------------------------------

class ConvBN(nn.Module):
    """conv (zero padding k/2, bias) optionally followed by BatchNorm (folded at export)."""

    def __init__(self, c_in, c_out, k=3, stride=1, groups=1, bn=False, conv3d=False):
        super().__init__()
        Conv = nn.Conv3d if conv3d else nn.Conv2d
        Norm = nn.BatchNorm3d if conv3d else nn.BatchNorm2d
        self.conv = Conv(c_in, c_out, k, stride=stride, padding=k // 2, groups=groups, bias=True)
        self.bn = Norm(c_out) if bn else None

    def forward(self, x):
        x = self.conv(x)
        if self.bn is not None:
            x = self.bn(x)
        return x


class Net(nn.Module):
    """Holds every conv under its layer-table name (dots replaced for nn.ModuleDict)."""

    def __init__(self):
        super().__init__()
        self.layers = nn.ModuleDict()
        self.order: List[str] = []

    def add(self, name, c_in, c_out, k=3, stride=1, groups=1, bn=False, conv3d=False):
        self.layers[name.replace(".", "__")] = ConvBN(c_in, c_out, k, stride, groups, bn, conv3d)
        self.order.append(name)

    def __call__(self, name, x):  # type: ignore[override]
        return self.layers[name.replace(".", "__")](x)


# ---------------------------------------------------------------------------------------
# Sampling helpers (floor + gather, zero outside; exactly NETWORK.md)
# ---------------------------------------------------------------------------------------

def interp_axis(vol: torch.Tensor, q: torch.Tensor, dim: int) -> torch.Tensor:
    """Linear interpolation of `vol` along `dim` at positions `q`.

    `q` has the same number of dims as `vol` and broadcasts to it except along `dim`, where
    it holds the query positions. `interp(v, q) = (1-w) v[floor q] + w v[floor q + 1]`,
    taps outside `[0, n-1]` are 0.
    """
    n = vol.shape[dim]
    q0f = torch.floor(q)
    w = q - q0f
    q0 = q0f.long()
    q1 = q0 + 1
    shape = list(vol.shape)
    shape[dim] = q.shape[dim]
    v0m = ((q0 >= 0) & (q0 <= n - 1)).to(vol.dtype)
    v1m = ((q1 >= 0) & (q1 <= n - 1)).to(vol.dtype)
    i0 = q0.clamp(0, n - 1).expand(shape)
    i1 = q1.clamp(0, n - 1).expand(shape)
    # `gather` needs an input at least as large as the index outside `dim`.
    src_shape = list(shape)
    src_shape[dim] = n
    src = vol.expand(src_shape)
    a = torch.gather(src, dim, i0) * v0m
    b = torch.gather(src, dim, i1) * v1m
    return (1.0 - w) * a + w * b


def samp_x(feat: torch.Tensor, xq: torch.Tensor) -> torch.Tensor:
    """`feat [B,C,H,W]` sampled along x at `xq [B,K,H,W]` -> `[B,C,K,H,W]` (zero outside)."""
    B, C, H, W = feat.shape
    K = xq.shape[1]
    vol = feat.unsqueeze(2).expand(B, C, K, H, W)
    return interp_axis(vol, xq.unsqueeze(1), dim=4)


def x_grid(like: torch.Tensor) -> torch.Tensor:
    W = like.shape[-1]
    return torch.arange(W, dtype=like.dtype, device=like.device).view(1, 1, 1, W)


def up(x: torch.Tensor, f: int) -> torch.Tensor:
    return F.interpolate(x, scale_factor=f, mode="bilinear", align_corners=False)


def gwc(fl: torch.Tensor, fr_s: torch.Tensor, groups: int) -> torch.Tensor:
    """Group-wise correlation: `fl [B,C,H,W]`, `fr_s [B,C,K,H,W]` -> `[B,G,K,H,W]`."""
    B, C, K, H, W = fr_s.shape
    cg = C // groups
    prod = fl.unsqueeze(2) * fr_s
    return prod.view(B, groups, cg, K, H, W).mean(dim=2)


# ---------------------------------------------------------------------------------------
# The network
# ---------------------------------------------------------------------------------------

class URSStereo(nn.Module):
    def __init__(self, cfg: Optional[dict] = None, zero_unc: bool = False):
        super().__init__()
        self.cfg = copy.deepcopy(cfg if cfg is not None else DEFAULT_CONFIG)
        self.zero_unc = zero_unc
        self.track_gates = False
        c = self.cfg
        st = c["stages"]
        bn = set(bn_layers(c))
        n = Net()

        def add(name, ci, co, k=3, stride=1, groups=1, conv3d=False):
            n.add(name, ci, co, k, stride, groups, bn=name in bn, conv3d=conv3d)

        def block(name, sep, ci, co):
            if sep:
                add(name + ".dw", ci, ci, 3, 1, ci)
                add(name + ".pw", ci, co, 1)
            else:
                add(name, ci, co, 3)

        t16, t8, t4 = st[0]["trunk"], st[1]["trunk"], st[2]["trunk"]
        stem = c["stem"]
        # 1. features (order = layer table)
        add("fnet.stem", c["c_in"], stem, 3, 2)
        add("fnet.down4.dw", stem, stem, 3, 2, stem)
        add("fnet.down4.pw", stem, t4, 1)
        add("fnet.res4.dw", t4, t4, 3, 1, t4)
        add("fnet.res4.pw", t4, t4, 1)
        add("fnet.down8.dw", t4, t4, 3, 2, t4)
        add("fnet.down8.pw", t4, t8, 1)
        add("fnet.res8.dw", t8, t8, 3, 1, t8)
        add("fnet.res8.pw", t8, t8, 1)
        add("fnet.down16.dw", t8, t8, 3, 2, t8)
        add("fnet.down16.pw", t8, t16, 1)
        add("fnet.res16.dw", t16, t16, 3, 1, t16)
        add("fnet.res16.pw", t16, t16, 1)
        add("fnet.head4", t4, st[2]["feat"], 3)
        add("fnet.head8", t8, st[1]["feat"], 3)
        add("fnet.head16", t16, st[0]["feat"], 3)
        # 2. context
        for i, s in enumerate(SCALES):
            block(f"cnet{s}", st[i]["separable"], st[i]["trunk"], 4 * st[i]["hidden"])
        # 3. 1/16 regularisation
        g16, r3 = st[0]["groups"], c["reg3d"]
        add("reg16.conv0", g16, r3, 3, conv3d=True)
        add("reg16.conv1", r3, r3, 3, conv3d=True)
        add("reg16.cls", r3, 1, 3, conv3d=True)
        # 4./5. GRUs and UGRSM heads
        for i, s in enumerate(SCALES):
            p = st[i]
            if s != 16:
                add(f"ugrsm{s}.conv", p["feat"] + 1, c["unc"], 3)
                add(f"ugrsm{s}.unc", c["unc"], 1, 3)
                add(f"ugrsm{s}.off", c["unc"], 1, 3)
            geo = p["groups"] * (2 * p["lookup_radius"] + 1)
            h, m = p["hidden"], p["motion"]
            add(f"gru{s}.enc", geo + 1, m, p["motion_kernel"])
            gin = h + m + 1
            for g in ("convz", "convr", "convq"):
                block(f"gru{s}.{g}", p["separable"], gin, h)
            block(f"gru{s}.head1", p["separable"], h, c["head"])
            add(f"gru{s}.head2", c["head"], 1, 3)
        # 6. mono + mutual
        m0, m1, m2 = c["mono"]
        add("mono.conv0", st[2]["feat"] + st[1]["feat"], m0)
        add("mono.conv1", m0, m1)
        add("mono.conv2", m1, m2)
        add("mono.out", m2, 1)
        f4 = st[2]["feat"]
        if c["mutual_iters"] > 0:
            add("mutual.stereo0", 2 * f4 + 2, c["mutual"])
            add("mutual.stereo1", c["mutual"], 1)
            add("mutual.mono0", 2 * f4 + 2, c["mutual"])
            add("mutual.mono1", c["mutual"], 1)
        # 7. DEM
        add("dem.conv0", f4 + 1, c["dem"])
        add("dem.slant", c["dem"], 2)
        self.net = n

    # -- helpers -------------------------------------------------------------------------
    def norm(self, s: int) -> float:
        return self.cfg["dmax"] / s

    def block(self, name: str, sep: bool, x: torch.Tensor) -> torch.Tensor:
        if sep:
            return self.net(name + ".pw", self.net(name + ".dw", x))
        return self.net(name, x)

    def features(self, x):
        n = self.net
        a = F.relu(n("fnet.stem", x))
        t4 = F.relu(n("fnet.down4.pw", F.relu(n("fnet.down4.dw", a))))
        t4 = F.relu(n("fnet.res4.pw", F.relu(n("fnet.res4.dw", t4))))
        t8 = F.relu(n("fnet.down8.pw", F.relu(n("fnet.down8.dw", t4))))
        t8 = F.relu(n("fnet.res8.pw", F.relu(n("fnet.res8.dw", t8))))
        t16 = F.relu(n("fnet.down16.pw", F.relu(n("fnet.down16.dw", t8))))
        t16 = F.relu(n("fnet.res16.pw", F.relu(n("fnet.res16.dw", t16))))
        return (t16, t8, t4), (n("fnet.head16", t16), n("fnet.head8", t8), n("fnet.head4", t4))

    def lookup(self, vol: torch.Tensor, p: torch.Tensor, L: int) -> torch.Tensor:
        """Geometry feature: `vol [B,G,K,H,W]`, `p [B,1,H,W]` -> `[B, G(2L+1), H, W]`."""
        B, G, K, H, W = vol.shape
        j = torch.arange(-L, L + 1, dtype=p.dtype, device=p.device).view(1, 1, 2 * L + 1, 1, 1)
        q = p.unsqueeze(1) + j  # [B,1,2L+1,H,W]
        g = interp_axis(vol, q, dim=2)
        return g.reshape(B, G * (2 * L + 1), H, W)

    def gru(self, si: int, vol, d0, h, ctx, center, out: Dict[str, torch.Tensor], key: str):
        s = SCALES[si]
        p = self.cfg["stages"][si]
        sep = p["separable"]
        cz, cr, cq = ctx
        n = self.net
        d = d0
        seq = []
        for i in range(p["iters"]):
            d = d.detach()  # RAFT practice: no gradient through the lookup position
            if center is None:
                pos = d
            else:
                pos = (d - center) / p["delta"] + p["radius"]
            geo = self.lookup(vol, pos, p["lookup_radius"])
            dn = d / self.norm(s)
            m = F.relu(n(f"gru{s}.enc", torch.cat([geo, dn], 1)))
            x = torch.cat([m, dn], 1)
            hx = torch.cat([h, x], 1)
            zp = self.block(f"gru{s}.convz", sep, hx) + cz
            rp = self.block(f"gru{s}.convr", sep, hx) + cr
            z = torch.sigmoid(zp)
            r = torch.sigmoid(rp)
            qp = self.block(f"gru{s}.convq", sep, torch.cat([r * h, x], 1)) + cq
            q = torch.tanh(qp)
            if self.track_gates:
                # gate pre-activations: logged (a saturated GRU learns nothing) and, in
                # training, kept in sigmoid/tanh's responsive range by a hinge penalty
                out[f"_gate{s}.{i + 1}"] = torch.stack([zp, rp, qp])
            h = (1 - z) * h + z * q
            dd = n(f"gru{s}.head2", F.relu(self.block(f"gru{s}.head1", sep, h)))
            d = d + dd
            out[f"{key}.iter{i + 1}"] = d
            seq.append(d)
        return d

    def context(self, si: int, t: torch.Tensor):
        s = SCALES[si]
        hdim = self.cfg["stages"][si]["hidden"]
        c = self.block(f"cnet{s}", self.cfg["stages"][si]["separable"], t)
        h0 = torch.tanh(c[:, :hdim])
        return h0, (c[:, hdim:2 * hdim], c[:, 2 * hdim:3 * hdim], c[:, 3 * hdim:4 * hdim])

    @staticmethod
    def align(M: torch.Tensor, D: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Per-image least-squares scale/shift of `M` to `D` over `mask` (sums in f64)."""
        B = M.shape[0]
        Md = M.double().reshape(B, -1)
        Dd = D.detach().double().reshape(B, -1)

        def solve(mk):
            mk = mk.double()
            n = mk.sum(1)
            sm = (Md * mk).sum(1)
            smm = (Md * Md * mk).sum(1)
            sd = (Dd * mk).sum(1)
            smd = (Md * Dd * mk).sum(1)
            det = n * smm - sm * sm
            ok = (n >= 16) & (det > 1e-6 * n * n)
            safe = torch.where(ok, det, torch.ones_like(det))
            s = (n * smd - sm * sd) / safe
            t = (sd - s * sm) / torch.where(n > 0, n, torch.ones_like(n))
            return ok, s, t

        ok1, s1, t1 = solve(mask.reshape(B, -1))
        ok2, s2, t2 = solve(torch.ones_like(Md))
        s = torch.where(ok1, s1, torch.where(ok2, s2, torch.zeros_like(s2)))
        t = torch.where(ok1, t1, torch.where(ok2, t2, Dd.mean(1)))
        out = s.view(B, 1) * Md + t.view(B, 1)
        return out.reshape(M.shape).to(M.dtype)

    # -- forward -------------------------------------------------------------------------
    def forward(self, left: torch.Tensor, right: torch.Tensor, aux: bool = False) -> Dict[str, torch.Tensor]:
        cfg = self.cfg
        st = cfg["stages"]
        n = self.net
        out: Dict[str, torch.Tensor] = {}
        B = left.shape[0]

        trunks, feats = self.features(torch.cat([left, right], 0))
        tL = [t[:B] for t in trunks]
        fL = [f[:B] for f in feats]
        fR = [f[B:] for f in feats]

        # 1/16 full volume
        K16 = cfg["dmax"] // 16
        f16l, f16r = fL[0], fR[0]
        dgrid = torch.arange(K16, dtype=left.dtype, device=left.device).view(1, K16, 1, 1)
        xq = x_grid(f16l) - dgrid  # [1,K,1,W] -> positions x - d (integers: exact taps)
        xq = xq.expand(B, K16, f16l.shape[2], f16l.shape[3])
        vol16 = gwc(f16l, samp_x(f16r, xq), st[0]["groups"])
        a = F.relu(n("reg16.conv0", vol16))
        a = F.relu(n("reg16.conv1", a))
        logits = n("reg16.cls", a)[:, 0]  # [B,K,H,W]
        P = torch.softmax(logits, dim=1)
        d16 = (P * dgrid).sum(1, keepdim=True)
        out["d16.init"] = d16
        h0, ctx = self.context(0, tL[0])
        d = self.gru(0, vol16, d16, h0, ctx, None, out, "d16")

        unc_logits = {}
        for si in (1, 2):
            s = SCALES[si]
            p = st[si]
            fl, fr = fL[si], fR[si]
            d_pred = 2.0 * up(d.detach(), 2)
            u = F.relu(n(f"ugrsm{s}.conv", torch.cat([fl, d_pred / self.norm(s)], 1)))
            ul = n(f"ugrsm{s}.unc", u)
            U = torch.sigmoid(ul)
            if self.zero_unc:
                U = torch.zeros_like(U)
            dO = p["offset_max"] * torch.tanh(n(f"ugrsm{s}.off", u))
            center = d_pred + U * dO
            unc_logits[s] = ul
            out[f"d{s}.pred"] = d_pred
            out[f"u{s}"] = U
            out[f"d{s}.center"] = center
            r, delta = p["radius"], p["delta"]
            c_det = center.detach()
            k = (torch.arange(2 * r + 1, dtype=left.dtype, device=left.device) - r).view(1, -1, 1, 1)
            xq = x_grid(fl) - (c_det + k * delta)  # [B,K,H,W]
            lv = gwc(fl, samp_x(fr, xq), p["groups"])
            if aux:
                # training only: the local volume itself, for the matching loss that gives
                # the scale's features a gradient of their own (not only through the GRU)
                out[f"_lv{s}"] = lv
            h0, ctx = self.context(si, tL[si])
            d = self.gru(si, lv, c_det, h0, ctx, c_det, out, f"d{s}")

        # 6. mono + mutual refinement at 1/4
        f4l, f4r, f8l = fL[2], fR[2], fL[1]
        M = n("mono.conv0", torch.cat([f4l, up(f8l, 2)], 1))
        M = n("mono.out", F.relu(n("mono.conv2", F.relu(n("mono.conv1", F.relu(M))))))
        out["mono.raw"] = M
        mask = out["u4"].detach() < cfg["conf_threshold"]
        ds = d.detach()
        dm = self.align(M, ds, mask)
        out["mono.aligned"] = dm
        nrm4 = self.norm(4)
        for t in range(cfg["mutual_iters"]):
            ds = ds.detach()
            dm_in = dm.detach()
            es = f4l - samp_x(f4r, x_grid(f4l) - ds)[:, :, 0]
            em = f4l - samp_x(f4r, x_grid(f4l) - dm_in)[:, :, 0]
            inp = torch.cat([es, em, ds / nrm4, dm_in / nrm4], 1)
            ds_new = ds + n("mutual.stereo1", F.relu(n("mutual.stereo0", inp)))
            dm = dm + n("mutual.mono1", F.relu(n("mutual.mono0", inp)))
            ds = ds_new
            out[f"mutual.stereo{t + 1}"] = ds
            out[f"mutual.mono{t + 1}"] = dm

        # 7. DEM
        ds_d = ds.detach()
        slant = n("dem.slant", F.relu(n("dem.conv0", torch.cat([f4l, ds_d / nrm4], 1))))
        out["dem.slant"] = slant
        H4, W4 = ds.shape[2], ds.shape[3]
        ox = (torch.arange(4 * W4, dtype=left.dtype, device=left.device) % 4 - 1.5).view(1, 1, 1, -1)
        oy = (torch.arange(4 * H4, dtype=left.dtype, device=left.device) % 4 - 1.5).view(1, 1, -1, 1)

        def rep4(x):
            return x.repeat_interleave(4, dim=2).repeat_interleave(4, dim=3)

        out["disp.full"] = 4.0 * rep4(ds_d) + ox * rep4(slant[:, 0:1]) + oy * rep4(slant[:, 1:2])
        out["unc.full"] = up(out["u4"], 4)
        if aux:
            out["_u8.logit"] = unc_logits[8]
            out["_u4.logit"] = unc_logits[4]
        return out


# ---------------------------------------------------------------------------------------
# BatchNorm folding
# ---------------------------------------------------------------------------------------

@torch.no_grad()
def fold_state_dict(model: URSStereo) -> Dict[str, torch.Tensor]:
    """Plain-conv `state_dict` with the layer-table names, BatchNorm folded in (f32)."""
    sd: Dict[str, torch.Tensor] = {}
    for name in model.net.order:
        m: ConvBN = model.net.layers[name.replace(".", "__")]
        w = m.conv.weight.detach().double().clone()
        b = m.conv.bias.detach().double().clone()
        if m.bn is not None:
            bn = m.bn
            scale = bn.weight.double() / torch.sqrt(bn.running_var.double() + bn.eps)
            w = w * scale.view(-1, *([1] * (w.dim() - 1)))
            b = (b - bn.running_mean.double()) * scale + bn.bias.double()
        sd[f"{name}.weight"] = w.float().contiguous()
        sd[f"{name}.bias"] = b.float().contiguous()
    return sd


def plain_model(cfg: dict, sd: Dict[str, torch.Tensor]) -> URSStereo:
    """A model without BatchNorm carrying a folded `state_dict` (the firmware's view)."""
    m = URSStereo(cfg)
    for mod in m.net.layers.values():
        mod.bn = None
    m.load_plain(sd)
    return m


def _load_plain(self: URSStereo, sd: Dict[str, torch.Tensor]):
    expected = set()
    for name in self.net.order:
        mod = self.net.layers[name.replace(".", "__")]
        if mod.bn is not None:
            raise ValueError("load_plain needs a model without BatchNorm")
        with torch.no_grad():
            mod.conv.weight.copy_(sd[f"{name}.weight"])
            mod.conv.bias.copy_(sd[f"{name}.bias"])
        expected |= {f"{name}.weight", f"{name}.bias"}
    extra = set(sd) - expected
    if extra:
        raise ValueError(f"unexpected tensors: {sorted(extra)[:5]}")


URSStereo.load_plain = _load_plain  # type: ignore[attr-defined]


def stage_output_names(cfg: dict) -> List[str]:
    names = ["d16.init"] + [f"d16.iter{i + 1}" for i in range(cfg["stages"][0]["iters"])]
    for si, s in ((1, 8), (2, 4)):
        names += [f"d{s}.pred", f"u{s}", f"d{s}.center"]
        names += [f"d{s}.iter{i + 1}" for i in range(cfg["stages"][si]["iters"])]
    names += ["mono.raw", "mono.aligned"]
    for t in range(cfg["mutual_iters"]):
        names += [f"mutual.stereo{t + 1}", f"mutual.mono{t + 1}"]
    names += ["dem.slant", "disp.full", "unc.full"]
    return names
