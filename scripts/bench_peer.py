#!/usr/bin/env python3
"""The int8 engine beside a peer: onnxruntime fp32 and static-QDQ int8 on the project's own
ONNX export of the same float model, one thread each, interleaved in one run.

    cargo build --release -p host-sim
    scripts/.venv-peer/bin/python scripts/bench_peer.py [--rounds 7 --per-round 3]

The venv: `python3 -m venv scripts/.venv-peer && scripts/.venv-peer/bin/pip install -r
scripts/requirements-peer.txt`. The ONNX export needs torch (the trainer's venv,
`train/.venv`, or `--torch-python`); it is made once per model into `--work` and reused
(the file names carry the model file's sha256, so a newly shipped model is exported again).

1. Export `models/default.safetensors` (scripts/export_peer_onnx.py).
2. Equality: a procedural pair (train/data.py, seed --seed) through `host-sim run --precision
   f32` (the f32 reference) and through onnxruntime fp32; max |Δ disparity| in px.
3. Static QDQ int8 (onnxruntime.quantization, per-channel weights, MinMax), calibrated on
   --calib procedural pairs of other seeds; never on /work/shared data.
4. Rounds: `host-sim bench --precisions int8` (its median of --per-round frames), then
   onnxruntime fp32 and int8 (--per-round frames each, after a warm-up), the order rotated
   per round; medians over the rounds and ratios. Times are of this machine and this run:
   only the ratios are comparable.

Writes --out.txt and --out.json (default docs/results/bench_peer).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import zlib

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(ROOT, "train"))


def write_png_gray(path: str, img: np.ndarray) -> None:
    """8-bit gray PNG (standard library only)."""
    img = np.ascontiguousarray(img, dtype=np.uint8)
    h, w = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def read_pfm(path: str) -> np.ndarray:
    """One-channel PFM (`Pf`), rows top to bottom."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"Pf":
            raise ValueError(f"{path}: not a one-channel PFM")
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(w * h * 4), dtype="<f4" if scale < 0 else ">f4")
    return np.flipud(data.reshape(h, w)).astype(np.float32)


def normalise(u8: np.ndarray) -> np.ndarray:
    return ((u8.astype(np.float32) - 128.0) / 128.0)[None, None]


def session(path: str):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def quantize(fp32: str, out: str, pairs) -> None:
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType,
                                          quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.it = iter([{"left": normalise(l), "right": normalise(r)} for l, r in pairs])

        def get_next(self):
            return next(self.it, None)

    pre = out + ".pre.onnx"
    quant_pre_process(fp32, pre, skip_symbolic_shape=True)
    quantize_static(pre, out, Reader(), quant_format=QuantFormat.QDQ, activation_type=QuantType.QInt8,
                    weight_type=QuantType.QInt8, per_channel=True, calibrate_method=CalibrationMethod.MinMax)
    os.remove(pre)


def time_ort(sess, feed, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        sess.run(None, feed)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def time_engine(host_sim: str, w: int, h: int, n: int, blob: str, tmp: str) -> float:
    js = os.path.join(tmp, "bench.json")
    subprocess.run([host_sim, "bench", "--precisions", "int8", "--width", str(w), "--height", str(h),
                    "--repeats", str(n), "--model", blob, "--json", js], check=True, stdout=subprocess.DEVNULL)
    with open(js) as f:
        v = json.load(f)
    (r,) = [r for r in v["results"] if r["precision"] == "int8"]
    return float(r["frame_ms"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--per-round", type=int, default=3)
    ap.add_argument("--calib", type=int, default=16, help="procedural calibration pairs for the QDQ model")
    ap.add_argument("--seed", type=int, default=1, help="seed of the equality-check pair")
    ap.add_argument("--host-sim", default=os.path.join(ROOT, "target", "release", "host-sim"))
    ap.add_argument("--safetensors", default=os.path.join(ROOT, "models", "default.safetensors"))
    ap.add_argument("--int8", default=os.path.join(ROOT, "models", "default.int8.urs"))
    ap.add_argument("--torch-python", default=os.path.join(ROOT, "train", ".venv", "bin", "python"))
    ap.add_argument("--work", default=os.path.join(ROOT, "out", "peer"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "bench_peer"))
    a = ap.parse_args()
    import onnxruntime as ort
    from data import make_pair  # train/data.py: numpy only

    W, H = a.width, a.height
    os.makedirs(a.work, exist_ok=True)
    # Keyed on the model file's contents: an export of an earlier model must never be reused.
    with open(a.safetensors, "rb") as f:
        tag = hashlib.sha256(f.read()).hexdigest()[:12]
    fp32 = os.path.join(a.work, f"model_{tag}_{W}x{H}.onnx")
    int8 = os.path.join(a.work, f"model_{tag}_{W}x{H}.qdq.onnx")
    if not os.path.exists(fp32):
        subprocess.run([a.torch_python, os.path.join(ROOT, "scripts", "export_peer_onnx.py"), a.safetensors, fp32,
                        "--width", str(W), "--height", str(H)], check=True)
    dmax = json.loads(subprocess.run([a.host_sim, "info", "--model", a.safetensors, "--json"], check=True,
                                     capture_output=True, text=True).stdout)["config"]["dmax"]

    # 2. equality with the f32 reference
    left, right, _ = make_pair(np.random.default_rng(a.seed), W, H, dmax)
    with tempfile.TemporaryDirectory() as tmp:
        lp, rp, dp = (os.path.join(tmp, n) for n in ("l.png", "r.png", "d.pfm"))
        write_png_gray(lp, left)
        write_png_gray(rp, right)
        subprocess.run([a.host_sim, "run", "--precision", "f32", "--model", a.safetensors, "--left", lp, "--right", rp,
                        "--out", dp], check=True, stdout=subprocess.DEVNULL)
        d_ref = read_pfm(dp)
    feed = {"left": normalise(left), "right": normalise(right)}
    s32 = session(fp32)
    d32 = s32.run(None, feed)[0][0, 0]
    if d32.shape != d_ref.shape:
        raise SystemExit(f"shapes differ: onnxruntime {d32.shape}, host-sim {d_ref.shape}")
    diff32 = np.abs(d32 - d_ref)

    # 3. static QDQ int8, calibrated on procedural pairs of other seeds
    if not os.path.exists(int8):
        pairs = [make_pair(np.random.default_rng(1000 + i), W, H, dmax)[:2] for i in range(a.calib)]
        quantize(fp32, int8, pairs)
    s8 = session(int8)
    d8 = s8.run(None, feed)[0][0, 0]
    diff8 = np.abs(d8 - d_ref)

    # 4. interleaved rounds
    for s in (s32, s8):
        time_ort(s, feed, 1)
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.rounds):
            r = {}
            order = ["engine", "ort_fp32", "ort_int8"]
            order = order[k % 3:] + order[:k % 3]
            for what in order:
                if what == "engine":
                    r[what] = time_engine(a.host_sim, W, H, a.per_round, a.int8, tmp)
                else:
                    r[what] = statistics.median(time_ort(s32 if what == "ort_fp32" else s8, feed, a.per_round))
            rounds.append(r)
            print(f"round {k + 1}/{a.rounds}: " + ", ".join(f"{n} {r[n]:.1f} ms" for n in ("engine", "ort_fp32", "ort_int8")),
                  file=sys.stderr)
    med = {n: statistics.median(r[n] for r in rounds) for n in ("engine", "ort_fp32", "ort_int8")}

    rel = lambda p: os.path.relpath(p, ROOT)  # noqa: E731
    res = {
        "width": W, "height": H, "rounds": a.rounds, "per_round": a.per_round, "threads": 1,
        "machine": {"cpu": platform.processor() or platform.machine(), "python": platform.python_version(),
                    "onnxruntime": ort.__version__, "cpus": os.cpu_count(),
                    "loadavg_1min_at_end": os.getloadavg()[0]},
        "models": {"safetensors": rel(a.safetensors), "int8_blob": rel(a.int8), "onnx_fp32": rel(fp32),
                   "onnx_qdq_int8": rel(int8), "calibration_pairs": a.calib},
        "check": {"pair": f"train/data.py make_pair seed {a.seed}, {W}x{H}",
                  "ort_fp32_vs_f32_reference_max_abs_px": float(diff32.max()),
                  "ort_fp32_vs_f32_reference_mean_abs_px": float(diff32.mean()),
                  "ort_int8_vs_f32_reference_max_abs_px": float(diff8.max()),
                  "ort_int8_vs_f32_reference_mean_abs_px": float(diff8.mean())},
        "median_ms": med,
        "ratios": {"engine_int8_over_ort_fp32": med["engine"] / med["ort_fp32"],
                   "engine_int8_over_ort_int8": med["engine"] / med["ort_int8"]},
        "rounds_ms": rounds,
    }
    c = res["check"]
    txt = "\n".join([
        f"bench_peer {W}x{H}, one thread, {a.rounds} interleaved rounds x {a.per_round} frames "
        f"(onnxruntime {ort.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end)",
        f"equality: onnxruntime fp32 vs host-sim f32 reference, disparity max |d| {c['ort_fp32_vs_f32_reference_max_abs_px']:.2e} px "
        f"(mean {c['ort_fp32_vs_f32_reference_mean_abs_px']:.2e}); QDQ int8 vs f32 reference: max {c['ort_int8_vs_f32_reference_max_abs_px']:.3f} px, "
        f"mean {c['ort_int8_vs_f32_reference_mean_abs_px']:.3f} px",
        f"{'path':<32} {'median ms':>10}",
        f"{'urs engine int8 (host-sim bench)':<32} {med['engine']:>10.2f}",
        f"{'onnxruntime fp32':<32} {med['ort_fp32']:>10.2f}",
        f"{'onnxruntime int8 (static QDQ)':<32} {med['ort_int8']:>10.2f}",
        f"engine int8 / onnxruntime fp32: {res['ratios']['engine_int8_over_ort_fp32']:.2f}x the time",
        f"engine int8 / onnxruntime int8: {res['ratios']['engine_int8_over_ort_int8']:.2f}x the time",
    ]) + "\n"
    sys.stdout.write(txt)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".txt", "w") as f:
        f.write(txt)
    with open(a.out + ".json", "w") as f:
        json.dump(res, f, indent=1)
        f.write("\n")
    print(f"wrote {a.out}.txt, .json", file=sys.stderr)


if __name__ == "__main__":
    main()
