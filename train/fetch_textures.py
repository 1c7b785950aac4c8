"""Builds the photographic texture bank for data.py from Debian packages.

    train/.venv/bin/python train/fetch_textures.py            # idempotent; ~1 GB download once

Each package is fetched with `apt-get download` and unpacked with `dpkg -x` into the
git-ignored `train/cache/debs/`; images are decoded (Pillow), converted to RGB and cut into
`TILE`×`TILE` tiles at a few down-scalings (a photo gives many tiles of different texture
scales), flat tiles dropped, and written to `train/cache/textures/bank.npy` (uint8
`[N, TILE, TILE, 3]`). The list of every source file used is written to
`train/texture_manifest.csv` (committed; a test checks that no Middlebury / KITTI image is in
it). Sources and licences: train/DATA-SOURCES.md.

Never lets an image of Middlebury or KITTI in: scikit-image ships `motorcycle_left/right`
(Middlebury 2014) and opencv-doc ships `aloe*` / `tsukuba*`; `FORBIDDEN` excludes those and
anything whose name says middlebury / kitti, and `check_manifest` refuses a manifest with one.
"""
from __future__ import annotations

import csv
import fnmatch
import io
import os
import struct
import subprocess
import sys
import zipfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CACHE = os.path.join(HERE, "cache")
DEBS = os.path.join(CACHE, "debs")
BANK = os.path.join(CACHE, "textures", "bank.npy")
# a random subset small enough to travel with the working tree to a GPU machine (no network there)
BANK_SMALL = os.path.join(CACHE, "textures", "bank_small.npy")
SMALL_TILES = 1000
MANIFEST = os.path.join(HERE, "texture_manifest.csv")
TILE = 128
MIN_STD = 6.0          # grey-level std below which a tile is (nearly) flat
MAX_TILES_PER_IMAGE = 24

# Debian package -> (glob of image files inside it, licence as its copyright file says)
PACKAGES = {
    "python3-skimage": ("*/skimage/data/*", "BSD-3-Clause (scikit-image data; per-file notes in skimage/data/README)"),
    "mate-backgrounds": ("*/backgrounds/mate/*", "GPL-2+ / CC-BY-SA (per file, debian/copyright)"),
    "ukui-wallpapers": ("*/backgrounds/*", "GPL-2+ / CC-BY-SA (debian/copyright)"),
    "nexuiz-textures": ("*/textures.pk3", "GPL-2+ (Nexuiz data, debian/copyright)"),
    "gimp-data": ("*/gimp/2.0/patterns/*", "GPL-3+ / public domain patterns (debian/copyright)"),
    "python3-sklearn": ("*/sklearn/datasets/images/*", "BSD-3-Clause; china.jpg/flower.jpg CC-BY 2.0 (debian/copyright)"),
}

# Images of the evaluation datasets (and synthetic test charts that are not textures).
FORBIDDEN = ["*motorcycle*", "*aloe*", "*tsukuba*", "*middlebury*", "*kitti*", "*venus*",
             "*teddy*", "*cones*"]
IMAGE_EXT = (".png", ".jpg", ".jpeg", ".tga", ".pat")
# texture-map kinds in the Nexuiz pack that are not surface colour
SKIP_SUFFIX = ("_norm", "_bump", "_gloss", "_glow", "_shirt", "_pants", "_reflect", "_alpha")


def forbidden(name: str) -> bool:
    base = name.lower()
    return any(fnmatch.fnmatch(base, pat) for pat in FORBIDDEN)


def check_manifest(path: str = MANIFEST) -> int:
    """Raises if any manifest row names a forbidden image; returns the number of rows."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    bad = [r["file"] for r in rows if forbidden(r["file"])]
    if bad:
        raise SystemExit(f"forbidden evaluation images in the manifest: {bad[:5]}")
    return len(rows)


def fetch(pkg: str) -> str:
    root = os.path.join(DEBS, pkg)
    if os.path.isdir(os.path.join(root, "usr")):
        return root
    os.makedirs(root, exist_ok=True)
    subprocess.run(["apt-get", "download", pkg], cwd=DEBS, check=True,
                   stdout=subprocess.DEVNULL)
    deb = [f for f in os.listdir(DEBS) if f.startswith(pkg + "_") and f.endswith(".deb")][0]
    subprocess.run(["dpkg", "-x", os.path.join(DEBS, deb), root], check=True)
    os.remove(os.path.join(DEBS, deb))
    return root


def read_gimp_pat(data: bytes):
    """GIMP .pat: big-endian header (size, version, w, h, bytes per pixel, 'GPAT', name)."""
    hsize, _ver, w, h, bpp = struct.unpack(">5I", data[:20])
    if data[20:24] != b"GPAT" or bpp not in (1, 2, 3, 4) or w * h * bpp > len(data) - hsize:
        raise ValueError("not a GIMP pattern")
    px = np.frombuffer(data[hsize:hsize + w * h * bpp], np.uint8).reshape(h, w, bpp)
    if bpp in (1, 2):
        px = np.repeat(px[:, :, :1], 3, axis=2)
    return px[:, :, :3]


def decode(name: str, data: bytes):
    from PIL import Image
    if name.lower().endswith(".pat"):
        return read_gimp_pat(data)
    im = Image.open(io.BytesIO(data))
    im.draft("RGB", (2048, 2048))  # JPEG: decode big photos at a reduced size
    return np.asarray(im.convert("RGB"))


def tiles_of(img: np.ndarray, rng: np.random.Generator):
    """Tiles at down-scalings 1, 2, 4, … while the image stays larger than a tile."""
    from PIL import Image
    out = []
    im = Image.fromarray(img)
    while min(im.size) >= TILE and len(out) < MAX_TILES_PER_IMAGE:
        a = np.asarray(im)
        h, w = a.shape[:2]
        n = min(6, (h // TILE) * (w // TILE))
        for _ in range(n):
            y = int(rng.integers(0, h - TILE + 1))
            x = int(rng.integers(0, w - TILE + 1))
            t = a[y:y + TILE, x:x + TILE]
            if t.astype(np.float32).mean(axis=2).std() >= MIN_STD:
                out.append(t)
        im = im.resize((max(1, im.size[0] // 2), max(1, im.size[1] // 2)), Image.BILINEAR)
    return out[:MAX_TILES_PER_IMAGE]


def sources(pkg: str, root: str):
    """(file name as recorded, bytes) of every image of a package."""
    pattern = PACKAGES[pkg][0]
    for d, _, files in os.walk(root):
        for f in sorted(files):
            path = os.path.join(d, f)
            rel = os.path.relpath(path, root)
            if not fnmatch.fnmatch("/" + rel, pattern) and not fnmatch.fnmatch("/" + rel, pattern + "/*"):
                continue
            if f.endswith(".pk3"):
                with zipfile.ZipFile(path) as z:
                    for n in sorted(z.namelist()):
                        stem = os.path.splitext(n)[0].lower()
                        if n.lower().endswith(IMAGE_EXT) and not stem.endswith(SKIP_SUFFIX):
                            yield f"{rel}:{n}", z.read(n)
            elif f.lower().endswith(IMAGE_EXT):
                with open(path, "rb") as fh:
                    yield rel, fh.read()


def main():
    os.makedirs(DEBS, exist_ok=True)
    os.makedirs(os.path.dirname(BANK), exist_ok=True)
    rng = np.random.default_rng(7)
    tiles, rows = [], []
    for pkg, (_, lic) in PACKAGES.items():
        root = fetch(pkg)
        n_img = n_tiles = 0
        for name, data in sources(pkg, root):
            if forbidden(name):
                print(f"  excluded (evaluation data): {pkg}:{name}")
                continue
            try:
                img = decode(name, data)
            except Exception as e:  # a file Pillow cannot read is skipped, and said
                print(f"  skipped {pkg}:{name}: {e}")
                continue
            t = tiles_of(img, rng)
            if not t:
                continue
            tiles += t
            n_img += 1
            n_tiles += len(t)
            rows.append({"package": pkg, "file": name, "tiles": len(t), "licence": lic})
        print(f"{pkg}: {n_img} images, {n_tiles} tiles")
    bank = np.stack(tiles)
    np.save(BANK + ".tmp.npy", bank)
    os.replace(BANK + ".tmp.npy", BANK)
    np.save(BANK_SMALL, bank[np.sort(rng.choice(len(bank), min(SMALL_TILES, len(bank)), replace=False))])
    with open(MANIFEST, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["package", "file", "tiles", "licence"])
        w.writeheader()
        w.writerows(rows)
    n = check_manifest()
    print(f"bank {bank.shape} ({bank.nbytes / 2**20:.0f} MiB) -> {BANK}; manifest {n} files -> {MANIFEST}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--check":
        print(f"manifest ok: {check_manifest()} files")
    else:
        main()
