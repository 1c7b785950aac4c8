#!/usr/bin/env python3
"""Instruction-count table of `scripts/cross-check.sh insn-count`, written into
docs/PERFORMANCE.md between `<!-- BEGIN insn-table -->` and `<!-- END insn-table -->`.

Inputs (in --dir): BOARD.txt from the QEMU plugin (`insn stage I N SPANS`, `insn run N`, ...)
and BOARD.log, the firmware's semihosting output, whose `cycles NAME` lines give the stage
names in the order of the plugin's stage indices (`Stage::ALL`). --info is
`host-sim info --json` of the firmware's model at the firmware frame: the executed MACs per
stage (recomputation included) and the model's.

Only the Python standard library (it runs on the host after the QEMU runs).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys

BEGIN, END = "<!-- BEGIN insn-table -->", "<!-- END insn-table -->"
BOARD_NAMES = {
    "mps2-an386": "Cortex-M4 (mps2-an386)",
    "mps2-an500": "Cortex-M7 (mps2-an500)",
    "mps3-an547": "Cortex-M55 (mps3-an547)",
    "virt": "RV32IMAC (virt)",
}


def read_counts(path: str) -> dict:
    out = {"stages": {}}
    with open(path) as f:
        for line in f:
            p = line.split()
            if len(p) >= 3 and p[0] == "insn":
                if p[1] == "stage":
                    out["stages"][int(p[2])] = int(p[3])
                elif p[2].isdigit():
                    out[p[1]] = int(p[2])
                else:
                    out[p[1]] = p[2]
    return out


def stage_names(log: str) -> list[str]:
    names = []
    with open(log, errors="replace") as f:
        for line in f:
            m = re.match(r"^cycles (\S+)\s+\d+\s*$", line)
            if m and m.group(1) != "total":
                names.append(m.group(1))
    return names


def table(dir_: str, info: dict, boards: list[str], command: str = "scripts/cross-check.sh insn-count") -> str:
    modules = info["modules"]
    exec_macs = {m["module"]: m["executed_macs"] for m in modules}
    model_macs = {m["module"]: m["macs"] for m in modules}
    order = [m["module"] for m in modules]
    counts, names = {}, None
    for b in boards:
        c = read_counts(os.path.join(dir_, f"{b}.txt"))
        if "run" not in c:
            raise SystemExit(f"{b}: no run span in {b}.txt (the firmware never reached its run-end mark)")
        if c.get("bad_marks", 0):
            raise SystemExit(f"{b}: {c['bad_marks']} unreadable or unbalanced marks")
        n = stage_names(os.path.join(dir_, f"{b}.log"))
        if n != order:
            raise SystemExit(f"{b}: firmware stages {n} are not host-sim's modules {order}")
        names = n
        counts[b] = c
    assert names is not None
    w, h = info["width"], info["height"]
    total_exec = info["executed_macs"]
    lines = [
        f"Firmware frame {w}×{h}, int8, `models/default.int8.urs`; instructions executed under "
        f"QEMU TCG (`{command}`). **QEMU is not cycle-accurate: these are "
        "instructions, not time.**",
        "",
        "MACs are those the engine executes (recomputation included, "
        "counted by the engine, `host_sim::eval::audit::executed_module_costs`); the model's are "
        f"{info['macs']:,} per frame, {total_exec:,} executed.",
        "",
        "| stage | MACs (executed) | " + " | ".join(f"{BOARD_NAMES.get(b, b)} insn | insn/MAC" for b in boards) + " |",
        "|---|---:|" + "---:|---:|" * len(boards),
    ]

    def row(label, macs, values):
        cells = [label, f"{macs:,}"]
        for v in values:
            cells += [f"{v:,}", f"{v / macs:.2f}" if macs else "–"]
        return "| " + " | ".join(cells) + " |"

    for i, s in enumerate(names):
        lines.append(row(s, exec_macs[s], [counts[b]["stages"].get(i, 0) for b in boards]))
    lines.append(row("**frame (run)**", total_exec, [counts[b]["run"] for b in boards]))
    lines.append("")
    lines.append("| | " + " | ".join(BOARD_NAMES.get(b, b) for b in boards) + " |")
    lines.append("|---|" + "---:|" * len(boards))
    lines.append("| engine creation (blob parse + `Int8Engine::new`) | " + " | ".join(f"{counts[b]['create']:,}" for b in boards) + " |")
    lines.append("| stages summed | " + " | ".join(f"{sum(counts[b]['stages'].values()):,}" for b in boards) + " |")
    lines.append("| whole program (boot, console, frame, report) | " + " | ".join(f"{counts[b]['total']:,}" for b in boards) + " |")
    differ = [s for s in names if exec_macs[s] != model_macs[s]]
    if differ:
        lines.append("")
        lines.append("Model MACs where they differ from the executed ones: " + ", ".join(
            f"{s} {model_macs[s]:,}" for s in differ) + ".")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--info", required=True)
    ap.add_argument("--boards", required=True, help="space-separated TARGET:BOARD pairs")
    ap.add_argument("--doc", required=True)
    ap.add_argument("--command", default="scripts/cross-check.sh insn-count", help="the command named in the table's caption")
    ap.add_argument("--block", default="insn-table", help="the doc's <!-- BEGIN/END BLOCK --> markers")
    a = ap.parse_args()
    begin, end = f"<!-- BEGIN {a.block} -->", f"<!-- END {a.block} -->"
    with open(a.info) as f:
        info = json.load(f)
    boards = [tb.split(":", 1)[1] for tb in a.boards.split()]
    t = table(a.dir, info, boards, a.command)
    with open(a.doc) as f:
        doc = f.read()
    if begin not in doc or end not in doc:
        raise SystemExit(f"{a.doc} has no {begin} … {end} block")
    head, rest = doc.split(begin, 1)
    _, tail = rest.split(end, 1)
    with open(a.doc, "w") as f:
        f.write(head + begin + "\n" + t + end + tail)
    sys.stdout.write(t)


if __name__ == "__main__":
    main()
