"""Procedural stereo pairs with exact ground truth (numpy, vectorised).

A scene is a stack of layers. Every layer is a plane in *left-image disparity space*,
`d(x, y) = a + b·x + c·y` (x, y = left-image pixel coordinates of the surface point),
cut out by a shape mask and painted with a procedural texture; mask and texture are
functions of the surface coordinates `(x_L, y)`, so the texture is fixed to the surface.
Both views are rendered by per-pixel ray casting: a right pixel `x_R` sees the point of a
layer with `x_L − d(x_L, y) = x_R`, i.e. `x_L = (x_R + a + c·y) / (1 − b)`; among the layers
that cover the pixel the one with the largest disparity (closest) wins (a z-buffer).
Images are supersampled (ss×ss samples per pixel) and then degraded photometrically,
independently per view (gain, gamma, offset, blur, noise). The ground truth is the left
view's disparity at pixel centres: `left(x, y)` matches `right(x − d, y)`.

`make_pair(rng, W, H, dmax)` → `(left u8 [H,W], right u8 [H,W], disp f32 [H,W])`.
"""
from __future__ import annotations

import os

import numpy as np

# ---------------------------------------------------------------------------------------
# procedural textures
# ---------------------------------------------------------------------------------------

_TAB = 256


class Noise:
    """Value noise on a hashed 256×256 lattice, smooth-step interpolation, fBm octaves."""

    def __init__(self, rng: np.random.Generator):
        self.tab = rng.random((_TAB, _TAB)).astype(np.float32)

    def value(self, u, v):
        iu = np.floor(u)
        iv = np.floor(v)
        fu = (u - iu).astype(np.float32)
        fv = (v - iv).astype(np.float32)
        iu = iu.astype(np.int64) & (_TAB - 1)
        iv = iv.astype(np.int64) & (_TAB - 1)
        iu1 = (iu + 1) & (_TAB - 1)
        iv1 = (iv + 1) & (_TAB - 1)
        t = self.tab
        su = fu * fu * (3 - 2 * fu)
        sv = fv * fv * (3 - 2 * fv)
        a = t[iv, iu] * (1 - su) + t[iv, iu1] * su
        b = t[iv1, iu] * (1 - su) + t[iv1, iu1] * su
        return a * (1 - sv) + b * sv

    def fbm(self, u, v, octaves, persistence, lacunarity=2.0):
        acc = np.zeros(np.shape(u), np.float32)
        amp, tot, f = 1.0, 0.0, 1.0
        for o in range(octaves):
            # shift each octave so the lattices do not line up
            acc += amp * self.value(u * f + 17.3 * o, v * f + 31.7 * o)
            tot += amp
            amp *= persistence
            f *= lacunarity
        return acc / tot


class Texture:
    """A random texture: fBm, stripes/checkers (repetitive), dots, or nearly flat."""

    def __init__(self, rng: np.random.Generator, allow_flat: bool = True):
        self.noise = Noise(rng)
        kind = rng.choice(["fbm", "fbm", "fbm", "stripes", "checker", "dots", "flat", "sharp"],
                          p=[0.22, 0.15, 0.12, 0.13, 0.07, 0.1, 0.1, 0.11])
        if kind == "flat" and not allow_flat:
            kind = "fbm"
        self.kind = kind
        self.scale = float(np.exp(rng.uniform(np.log(1.5), np.log(40.0))))  # pixels per cell
        self.octaves = int(rng.integers(2, 7))
        self.pers = float(rng.uniform(0.35, 0.75))
        self.base = float(rng.uniform(0.2, 0.8))
        self.contrast = float(np.exp(rng.uniform(np.log(0.12), np.log(0.9))))
        if kind == "flat":
            self.contrast = float(rng.uniform(0.0, 0.04))
        th = rng.uniform(0, np.pi)
        self.dir = (np.cos(th), np.sin(th))
        self.period = float(np.exp(rng.uniform(np.log(3.0), np.log(24.0))))
        self.ox, self.oy = rng.uniform(0, 1000, 2)
        self.thr = float(rng.uniform(0.35, 0.65))

    def __call__(self, x, y):
        u = (x + self.ox) / self.scale
        v = (y + self.oy) / self.scale
        if self.kind == "stripes":
            ph = (x * self.dir[0] + y * self.dir[1]) / self.period
            t = 0.5 + 0.5 * np.sin(2 * np.pi * ph)
            t = 0.75 * t + 0.25 * self.noise.fbm(u, v, 3, 0.5)
        elif self.kind == "checker":
            cu = np.floor((x * self.dir[0] + y * self.dir[1]) / self.period)
            cv = np.floor((-x * self.dir[1] + y * self.dir[0]) / self.period)
            t = ((cu + cv) % 2).astype(np.float32)
            t = 0.8 * t + 0.2 * self.noise.fbm(u, v, 3, 0.5)
        elif self.kind == "dots":
            n = self.noise.value(x / 1.3 + self.ox, y / 1.3 + self.oy)
            t = (n > 0.8).astype(np.float32) * 0.8 + 0.2 * self.noise.fbm(u, v, 2, 0.5)
        elif self.kind == "sharp":
            t = (self.noise.fbm(u, v, self.octaves, self.pers) > self.thr).astype(np.float32)
            t = 0.85 * t + 0.15 * self.noise.fbm(u * 4, v * 4, 2, 0.5)
        else:  # fbm / flat
            t = self.noise.fbm(u, v, self.octaves, self.pers)
        return self.base + self.contrast * (t - 0.5) * 2.0


# ---------------------------------------------------------------------------------------
# layers
# ---------------------------------------------------------------------------------------

_BANK = None
PHOTO_P = 0.6  # share of surfaces textured with a photograph / texture tile (when a bank exists)


def texture_bank():
    """The tile bank of fetch_textures.py (memory-mapped, shared by workers), or None."""
    global _BANK
    if _BANK is None:
        d = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cache", "textures")
        paths = [p for p in (os.path.join(d, "bank.npy"), os.path.join(d, "bank_small.npy")) if os.path.exists(p)]
        _BANK = np.load(paths[0], mmap_mode="r") if paths else False
    return _BANK if _BANK is not False else None


class PhotoTexture:
    """A tile of a real photograph or texture, fixed to the surface: scaled (texels per
    pixel), rotated, mirror-tiled, bilinear; RGB (each view converts to grey itself)."""

    kind = "photo"

    def __init__(self, rng: np.random.Generator, bank):
        self.tile = np.asarray(bank[int(rng.integers(0, bank.shape[0]))], np.float32) / 255.0
        self.scale = float(np.exp(rng.uniform(np.log(0.4), np.log(3.0))))  # texels per pixel
        th = rng.uniform(0, 2 * np.pi) if rng.random() < 0.5 else 0.0
        self.c, self.s = float(np.cos(th)), float(np.sin(th))
        self.ox, self.oy = rng.uniform(0, 4096, 2)
        self.gain = float(np.exp(rng.uniform(np.log(0.5), np.log(1.3))))
        self.bias = float(rng.uniform(-0.15, 0.15))

    def __call__(self, x, y):
        n = self.tile.shape[0]
        u = (self.c * x - self.s * y) * self.scale + self.ox
        v = (self.s * x + self.c * y) * self.scale + self.oy
        iu, iv = np.floor(u), np.floor(v)
        fu, fv = (u - iu)[..., None].astype(np.float32), (v - iv)[..., None].astype(np.float32)

        def mirror(i):  # reflect-tiling: period 2n, no seams
            i = i.astype(np.int64) % (2 * n)
            return np.where(i < n, i, 2 * n - 1 - i)
        u0, u1, v0, v1 = mirror(iu), mirror(iu + 1), mirror(iv), mirror(iv + 1)
        t = self.tile
        a = t[v0, u0] * (1 - fu) + t[v0, u1] * fu
        b = t[v1, u0] * (1 - fu) + t[v1, u1] * fu
        rgb = a * (1 - fv) + b * fv
        return 0.5 + (rgb - 0.5) * self.gain + self.bias


def make_texture(rng, allow_flat):
    bank = texture_bank()
    if bank is not None and rng.random() < PHOTO_P:
        return PhotoTexture(rng, bank)
    return Texture(rng, allow_flat=allow_flat)


class Layer:
    def __init__(self, rng, W, H, dmax, background=False, d_bg=0.0):
        self.tex = make_texture(rng, allow_flat=not background or rng.random() < 0.3)
        self.background = background
        # disparity: mostly small (log-uniform), objects in front of the background,
        # sometimes close to dmax
        hi = dmax - 1.0
        if background:
            d0 = float(np.exp(rng.uniform(np.log(0.5), np.log(hi * 0.4))))
        else:
            d0 = d_bg + float(np.exp(rng.uniform(np.log(0.5), np.log(max(hi - d_bg, 1.0)))))
        slanted = rng.random() < 0.5
        gx = rng.normal(0, 0.08) if slanted else 0.0
        gy = rng.normal(0, 0.15) if slanted else 0.0
        if background and rng.random() < 0.4:  # ground plane: disparity grows downwards
            gy = abs(rng.normal(0, 0.25))
        gx = float(np.clip(gx, -0.3, 0.3))
        # keep d in [0.25, dmax-1] over the region the right view can see
        xs = np.array([0.0, W + dmax, 0.0, W + dmax])
        ys = np.array([0.0, 0.0, H, H])
        cx, cy = rng.uniform(0, W), rng.uniform(0, H)
        for _ in range(20):
            d = d0 + gx * (xs - cx) + gy * (ys - cy)
            if d.min() >= 0.25 and d.max() <= hi:
                break
            gx *= 0.6
            gy *= 0.6
            if abs(gx) < 1e-3 and abs(gy) < 1e-3:
                gx = gy = 0.0
        d0 = float(np.clip(d0, 0.25, hi))
        self.b = gx
        self.c = gy
        self.a = d0 - gx * cx - gy * cy
        # shape
        self.shape = rng.choice(["ellipse", "rect", "poly", "bar", "blob"],
                                p=[0.22, 0.22, 0.2, 0.16, 0.2])
        self.cx, self.cy = cx, cy
        size = float(np.exp(rng.uniform(np.log(4), np.log(0.6 * max(W, H)))))
        self.rx = size
        self.ry = size * float(np.exp(rng.uniform(-0.8, 0.8)))
        self.th = float(rng.uniform(0, np.pi))
        if self.shape == "bar":
            self.rx = float(rng.uniform(0.4, 3.0))  # half width: thin structures
            self.ry = float(rng.uniform(0.3, 1.2) * max(W, H))
            if rng.random() < 0.5:
                self.th = float(rng.normal(0, 0.15))  # mostly vertical poles
        if self.shape == "poly":
            k = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            self.normals = np.stack([np.cos(ang), np.sin(ang)], 1)
            self.offsets = size * rng.uniform(0.4, 1.0, k)
        if self.shape == "blob":
            self.blob_noise = Noise(rng)
            self.blob_scale = size / 2.0
            self.blob_thr = float(rng.uniform(0.45, 0.6))
        # holes (a surface with a see-through pattern) sometimes
        self.holes = (not background) and rng.random() < 0.1
        # colour of a procedural texture (the views weigh colours differently into grey)
        self.tint = np.exp(rng.normal(0, 0.25, 3)).astype(np.float32)

    def disp(self, x, y):
        return self.a + self.b * x + self.c * y

    def x_left(self, xr, y):
        """Left-surface x seen by right pixel `xr` on row `y`."""
        return (xr + self.a + self.c * y) / (1.0 - self.b)

    def mask(self, x, y):
        if self.background:
            return np.ones(np.shape(x), bool)
        dx, dy = x - self.cx, y - self.cy
        c, s = np.cos(self.th), np.sin(self.th)
        u = c * dx + s * dy
        v = -s * dx + c * dy
        if self.shape == "ellipse":
            m = (u / self.rx) ** 2 + (v / self.ry) ** 2 <= 1.0
        elif self.shape in ("rect", "bar"):
            m = (np.abs(u) <= self.rx) & (np.abs(v) <= self.ry)
        elif self.shape == "poly":
            m = np.ones(np.shape(x), bool)
            for nrm, off in zip(self.normals, self.offsets):
                m &= dx * nrm[0] + dy * nrm[1] <= off
        else:
            n = self.blob_noise.fbm(x / self.blob_scale, y / self.blob_scale, 3, 0.5)
            r2 = (u / (2 * self.rx)) ** 2 + (v / (2 * self.ry)) ** 2
            m = (n - 0.25 * r2) > self.blob_thr - 0.25
        if self.holes:
            m &= ((np.floor(x / 6) + np.floor(y / 6)) % 3) != 0
        return m


def _render(layers, xs, ys, view, texture=True):
    """Ray cast `view` ('L' or 'R') at sample positions -> (intensity, disparity)."""
    best_d = np.full(xs.shape, -np.inf, np.float32)
    best_i = np.full(xs.shape, -1, np.int32)
    best_x = np.zeros(xs.shape, np.float32)
    for i, ly in enumerate(layers):
        xl = xs if view == "L" else ly.x_left(xs, ys)
        m = ly.mask(xl, ys)
        d = ly.disp(xl, ys)
        win = m & (d > best_d)
        best_d = np.where(win, d, best_d)
        best_i = np.where(win, i, best_i)
        best_x = np.where(win, xl, best_x)
    img = np.zeros(xs.shape + (3,), np.float32)
    if not texture:
        return img[..., 0], best_d
    for i, ly in enumerate(layers):
        sel = best_i == i
        if sel.any():
            t = ly.tex(best_x[sel], ys[sel])
            img[sel] = t if t.ndim == 2 else t[:, None] * ly.tint
    return img, best_d


def _blur(img, sigma):
    if sigma < 0.2:
        return img
    r = int(np.ceil(2.5 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    p = np.pad(img, r, mode="edge")
    tmp = sum(k[i] * p[:, i:i + img.shape[1]] for i in range(2 * r + 1))
    return sum(k[i] * tmp[i:i + img.shape[0], :] for i in range(2 * r + 1))


def _to_gray(rng, rgb):
    """Colour to grey with this view's own channel weights (camera spectral response)."""
    w = np.array([0.299, 0.587, 0.114]) * np.exp(rng.normal(0, 0.15, 3))
    return rgb @ (w / w.sum()).astype(np.float32)


def _photometric(rng, img):
    gain = rng.uniform(0.75, 1.25)
    gamma = np.exp(rng.uniform(-0.25, 0.25))
    off = rng.uniform(-0.06, 0.06)
    out = np.clip(img, 0, 1) ** gamma * gain + off
    # smooth brightness variation (vignetting / lighting)
    H, W = img.shape
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    out *= 1.0 + rng.uniform(-0.08, 0.08) * ((xx / W - 0.5) * 2) + rng.uniform(-0.05, 0.05) * ((yy / H - 0.5) * 2)
    out = _blur(out, rng.uniform(0, 1.0) if rng.random() < 0.5 else 0.0)
    out = out + rng.normal(0, rng.uniform(0.0, 4.0) / 255.0, out.shape)
    return np.clip(np.round(out * 255.0), 0, 255).astype(np.uint8)


def disparity_profile(rng, W, H, dmax):
    n = int(rng.integers(2, 12))
    bg = Layer(rng, W, H, dmax, background=True)
    layers = [bg]
    layers += [Layer(rng, W, H, dmax, d_bg=0.5 * bg.disp(W / 2, H / 2) if rng.random() < 0.8 else 0.0)
               for _ in range(n)]
    return layers


def make_pair(rng: np.random.Generator, W: int = 256, H: int = 128, dmax: int = 128, ss: int = 2,
              right_gt: bool = False):
    """One stereo pair: uint8 left, uint8 right ([H, W], gray) and f32 left disparity.

    With `right_gt`, also the right view's disparity (`right(x) matches left(x + d)`), used
    for the mirror augmentation (flip both views horizontally and swap them)."""
    layers = disparity_profile(rng, W, H, dmax)
    # supersampling grid (pixel centres at integer coordinates)
    o = (np.arange(ss, dtype=np.float32) + 0.5) / ss - 0.5
    ys = (np.arange(H, dtype=np.float32)[:, None, None, None] + o[None, :, None, None])
    xs = (np.arange(W, dtype=np.float32)[None, None, :, None] + o[None, None, None, :])
    ys, xs = np.broadcast_arrays(ys, xs)
    ys = ys.reshape(H * ss, W * ss).copy()
    xs = xs.reshape(H * ss, W * ss).copy()
    left_hr, _ = _render(layers, xs, ys, "L")
    right_hr, _ = _render(layers, xs, ys, "R")
    left = _to_gray(rng, left_hr.reshape(H, ss, W, ss, 3).mean(axis=(1, 3)))
    right = _to_gray(rng, right_hr.reshape(H, ss, W, ss, 3).mean(axis=(1, 3)))
    # exact GT at pixel centres
    yc, xc = np.mgrid[0:H, 0:W].astype(np.float32)
    _, disp = _render(layers, xc, yc, "L", texture=False)
    out = (_photometric(rng, left), _photometric(rng, right), disp.astype(np.float32))
    if right_gt:
        _, disp_r = _render(layers, xc, yc, "R", texture=False)
        out = out + (disp_r.astype(np.float32),)
    return out


def make_batch(rng, n, W, H, dmax):
    ls, rs, ds = zip(*(make_pair(rng, W, H, dmax) for _ in range(n)))
    return np.stack(ls), np.stack(rs), np.stack(ds)


def check_pair(left, right, disp, tol=12):
    """Sanity: warping the right view with the GT reproduces the left on most pixels."""
    H, W = disp.shape
    xr = np.arange(W)[None, :] - disp
    x0 = np.floor(xr).astype(int)
    w = xr - x0
    ok = (x0 >= 0) & (x0 + 1 < W)
    x0c = np.clip(x0, 0, W - 2)
    rows = np.arange(H)[:, None]
    r = right.astype(np.float32)
    warped = (1 - w) * r[rows, x0c] + w * r[rows, x0c + 1]
    err = np.abs(warped - left.astype(np.float32))[ok]
    return float(np.median(err))


if __name__ == "__main__":
    import time
    rng = np.random.default_rng(0)
    t = time.time()
    for _ in range(10):
        l, r, d = make_pair(rng)
    print(f"{(time.time() - t) / 10 * 1000:.1f} ms / pair 256x128; d range {d.min():.2f}..{d.max():.2f}")
    print("median |left - warp(right, gt)|:", check_pair(l, r, d))
