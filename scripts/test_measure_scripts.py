#!/usr/bin/env python3
"""Known-answer checks for the measurement scripts that run without QEMU or onnxruntime:
scripts/qemu-insn-count/insn_table.py (the PERFORMANCE.md table from plugin outputs), the
FP-instruction classifier of the cross-check (scripts/fp_insn.awk; needs awk) and the file
helpers of scripts/bench_peer.py (PNG writer, PFM reader; need numpy, skipped without).

    python3 scripts/test_measure_scripts.py        (or: pytest scripts/test_measure_scripts.py)
"""

import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "qemu-insn-count"))
import insn_table  # noqa: E402

MODULES = ["features", "context", "gru4"]


def _fixture(tmp, boards, bad_marks=0, names=MODULES):
    info = {"width": 96, "height": 64, "macs": 900, "executed_macs": 1000,
            "modules": [{"module": "features", "macs": 500, "executed_macs": 500},
                        {"module": "context", "macs": 300, "executed_macs": 200},
                        {"module": "gru4", "macs": 100, "executed_macs": 300}]}
    for k, b in enumerate(boards):
        with open(os.path.join(tmp, f"{b}.txt"), "w") as f:
            f.write(f"insn total {20000 + k}\ninsn marks 9\ninsn bad_marks {bad_marks}\ninsn arg_register found\n"
                    f"insn create 700\ninsn run {9000 + k}\n"
                    f"insn stage 0 5000 1\ninsn stage 1 {1000 + k} 3\ninsn stage 2 3000 1\n")
        with open(os.path.join(tmp, f"{b}.log"), "w") as f:
            f.write("digest disp=0 unc=0 w=96 h=64\n")
            f.write("".join(f"cycles {n:<9} {123:>12}\n" for n in names))
            f.write("cycles total            369 (SysTick)\n")
    return info


def test_insn_table_rows_and_ratios():
    with tempfile.TemporaryDirectory() as tmp:
        info = _fixture(tmp, ["mps2-an386", "virt"])
        t = insn_table.table(tmp, info, ["mps2-an386", "virt"])
    assert "QEMU is not cycle-accurate" in t
    assert "the model's are 900 per frame, 1,000 executed" in t
    assert "| features | 500 | 5,000 | 10.00 | 5,000 | 10.00 |" in t
    assert "| context | 200 | 1,000 | 5.00 | 1,001 | 5.00 |" in t
    assert "| gru4 | 300 | 3,000 | 10.00 | 3,000 | 10.00 |" in t
    assert "| **frame (run)** | 1,000 | 9,000 | 9.00 | 9,001 | 9.00 |" in t
    assert "| engine creation (blob parse + `Int8Engine::new`) | 700 | 700 |" in t
    assert "| stages summed | 9,000 | 9,001 |" in t
    assert "Model MACs where they differ from the executed ones: context 300, gru4 100." in t


def _fails(fn):
    try:
        fn()
    except SystemExit:
        return True
    return False


def test_insn_table_refuses_bad_runs():
    with tempfile.TemporaryDirectory() as tmp:
        info = _fixture(tmp, ["virt"], bad_marks=1)
        assert _fails(lambda: insn_table.table(tmp, info, ["virt"]))
    with tempfile.TemporaryDirectory() as tmp:
        info = _fixture(tmp, ["virt"], names=["features", "gru4", "context"])
        assert _fails(lambda: insn_table.table(tmp, info, ["virt"]))
    with tempfile.TemporaryDirectory() as tmp:
        info = _fixture(tmp, ["virt"])
        with open(os.path.join(tmp, "virt.txt"), "w") as f:
            f.write("insn total 5\n")  # the firmware never reached its run-end mark
        assert _fails(lambda: insn_table.table(tmp, info, ["virt"]))


def test_insn_table_replaces_only_its_block():
    with tempfile.TemporaryDirectory() as tmp:
        info = _fixture(tmp, ["virt"])
        with open(os.path.join(tmp, "info.json"), "w") as f:
            json.dump(info, f)
        doc = os.path.join(tmp, "doc.md")
        with open(doc, "w") as f:
            f.write(f"head\n{insn_table.BEGIN}\nold\n{insn_table.END}\ntail\n")
        argv = sys.argv
        sys.argv = ["insn_table.py", "--dir", tmp, "--info", os.path.join(tmp, "info.json"), "--boards", "riscv32:virt",
                    "--doc", doc]
        try:
            insn_table.main()
        finally:
            sys.argv = argv
        s = open(doc).read()
    assert s.startswith(f"head\n{insn_table.BEGIN}\nFirmware frame 96×64")
    assert s.endswith(f"{insn_table.END}\ntail\n")
    assert "old" not in s


def test_bench_peer_png_and_pfm():
    try:
        import numpy as np
    except ImportError:
        print("numpy not installed: bench_peer helpers not checked")
        return
    sys.path.insert(0, HERE)
    import bench_peer as bp
    img = (np.arange(12, dtype=np.uint8) * 20).reshape(3, 4)
    with tempfile.TemporaryDirectory() as tmp:
        p = os.path.join(tmp, "a.png")
        bp.write_png_gray(p, img)
        b = open(p, "rb").read()
        assert b[:8] == b"\x89PNG\r\n\x1a\n"
        w, h, depth, colour = struct.unpack(">IIBB", b[16:26])
        assert (w, h, depth, colour) == (4, 3, 8, 0)
        n = struct.unpack(">I", b[33:37])[0]
        assert b[37:41] == b"IDAT"
        raw = zlib.decompress(b[41:41 + n])
        rows = [raw[y * 5 + 1:(y + 1) * 5] for y in range(3)]
        assert [list(r) for r in rows] == img.tolist()
        q = os.path.join(tmp, "a.pfm")
        vals = np.array([[1.0, 2.0], [3.0, 4.0]], np.float32)  # top row first
        with open(q, "wb") as f:
            f.write(b"Pf\n2 2\n-1.0\n" + np.flipud(vals).astype("<f4").tobytes())  # PFM: bottom row first
        assert bp.read_pfm(q).tolist() == vals.tolist()


# A synthetic `llvm-objdump -d -C --no-show-raw-insn` listing: tab-separated address, mnemonic,
# operands, as llvm-objdump prints them.
_LISTING = """
00000100 <$t>:
00000100 <helium_int8>:
     100: \tvldrw.u32\tq0, [r0]
     104: \tvmla.s32\tq1, q0, r2
     108: \tvpush\t{d8, d9}
     10c: \tvmov\ts0, r1
     110: \tvldr\ts2, [sp, #4]
     114: \tvmrs\tr0, p0
     118: \tbx\tlr
00000200 <float_add>:
     200: \tvadd.f32\ts0, s1, s2
00000300 <float_convert>:
     300: \tvcvt.s32.f32\ts0, s0
00000400 <fpscr_read>:
     400: \tvmrs\tr0, fpscr
00000500 <double_compare>:
     500: \tvcmp.f64\td0, d1
00000600 <soft_float_call>:
     600: \tbl\t0x700 <__aeabi_fadd>
00000800 <vector_abs_on_d>:
     800: \tvabs\td0, d1
"""


def _fp_functions(mve):
    awk = os.path.join(HERE, "fp_insn.awk")
    out = subprocess.run(["awk", "-v", "helpers=^__aeabi_f", "-v", "mve=" + ("1" if mve else ""), "-f", awk],
                         input=_LISTING, capture_output=True, text=True, check=True).stdout
    return sorted(set(out.split()))


def test_fp_classifier_strict_and_helium():
    if shutil.which("awk") is None:
        print("skip: no awk")
        return
    fp = ["double_compare", "float_add", "float_convert", "fpscr_read", "soft_float_call", "vector_abs_on_d"]
    # everywhere but thumbv8m.main, any v* instruction counts (the Helium function too)
    assert _fp_functions(mve=False) == sorted(fp + ["helium_int8"]), _fp_functions(mve=False)
    # on the Cortex-M55 build, Helium integer code and s/d register moves are not FP
    assert _fp_functions(mve=True) == sorted(fp), _fp_functions(mve=True)


def test_profile_whole_run_and_one_stage():
    """profile.py charges blocks to the symbol at or below them, whole run or one stage."""
    with tempfile.TemporaryDirectory() as tmp:
        nm = os.path.join(tmp, "fw.nm")
        with open(nm, "w") as f:
            f.write("00001000 T alpha\n00001101 T beta\n00002000 t $t.0\n00002000 T gamma\n")
        blocks = os.path.join(tmp, "fw.blocks")
        with open(blocks, "w") as f:
            # alpha 10x3 + 4x5; beta (Thumb bit set on the symbol) 6x10; gamma 2x7
            f.write("block 0x1000 10 3\nblock 0x1080 4 5\nblock 0x1101 6 10\nblock 0x2004 2 7\n")
            f.write("stage_block 2 0x1000 10 1\nstage_block 2 0x2004 2 7\nstage_block 0 0x1101 6 10\n")
        log = os.path.join(tmp, "fw.log")
        with open(log, "w") as f:
            f.write("".join(f"cycles {n:<9} {1:>12}\n" for n in ["features", "context", "gru4"]))
            f.write("cycles total 3 (SysTick)\n")
        run = [sys.executable, os.path.join(HERE, "qemu-insn-count", "profile.py"), blocks, nm]
        whole = subprocess.run(run, capture_output=True, text=True, check=True).stdout.splitlines()
        assert whole[0].startswith("124 instructions in 3 functions"), whole
        assert whole[1].split()[0] == "60" and whole[1].endswith("beta"), whole
        assert whole[2].split()[0] == "50" and whole[2].endswith("alpha"), whole
        one = subprocess.run(run + ["--stage", "gru4", "--log", log], capture_output=True, text=True, check=True).stdout.splitlines()
        assert one[0] == "24 instructions in 2 functions (stage gru4)", one
        assert one[1].split()[0] == "14" and one[1].endswith("gamma"), one
        bad = subprocess.run(run + ["--stage", "nope", "--log", log], capture_output=True, text=True)
        assert bad.returncode == 2 and "unknown stage" in bad.stderr, bad


if __name__ == "__main__":
    for name, fn in sorted(globals().items()):
        if name.startswith("test_") and callable(fn):
            fn()
            print("ok", name)
