#!/usr/bin/env python3
"""Per-function executed instructions from the insn_count plugin's `blocks=` output.

    profile.py BLOCKS NM_OUTPUT [--top N] [--stage I]

BLOCKS: `block 0xVADDR INSNS EXECS` lines; NM_OUTPUT: `llvm-nm -n -C --defined-only ELF`
(address, type, name). A block is charged to the function symbol at or below its start
address (the Thumb bit cleared); instructions = INSNS x EXECS. Prints the top functions
with their share of all counted instructions. `--stage I` counts only the executions inside
firmware stage I (`stage_block I 0xVADDR INSNS EXECS` lines; the index is the firmware's
`Stage` order, printed by --stages). `--lines ELF` charges each block to the innermost
inlined function and source line of its first instruction instead (`llvm-addr2line -i`),
which is what tells the parts of a big inlined kernel apart. Standard library only."""

import argparse
import bisect
import collections
import os
import subprocess
import sys


def load_symbols(lines):
    syms = []
    for line in lines:
        parts = line.rstrip("\n").split(" ", 2)
        if len(parts) < 3 or parts[1] not in ("t", "T", "W", "w"):
            continue
        name = parts[2]
        # Arm mapping symbols ($t/$a/$d) and the assembler's local labels (`.L0 ` on
        # RISC-V, emitted for relaxation), which would swallow every following function.
        if name.startswith("$") or name.startswith(".L"):
            continue
        syms.append((int(parts[0], 16) & ~1, name))
    syms.sort()
    return syms


def blocks_of(block_lines, stage=None):
    """`(start address, instructions, executions)` of each block: of the whole run, or
    (`stage` = index) of one stage."""
    for line in block_lines:
        f = line.split()
        if stage is None:
            if len(f) != 4 or f[0] != "block":
                continue
        else:
            if len(f) != 5 or f[0] != "stage_block" or int(f[1]) != stage:
                continue
            f = f[1:]
        yield int(f[1], 16) & ~1, int(f[2]), int(f[3])


def profile(block_lines, syms, stage=None):
    """Instructions per function: of the whole run, or (`stage` = index) of one stage."""
    addrs = [a for a, _ in syms]
    per_fn = collections.Counter()
    total = 0
    for va, n, execs in blocks_of(block_lines, stage):
        i = bisect.bisect_right(addrs, va) - 1
        name = syms[i][1] if i >= 0 else "?"
        per_fn[name] += n * execs
        total += n * execs
    return per_fn, total


def innermost_lines(elf, addrs):
    """`{addr: "function @ file:line"}` of the innermost inlined frame at each address."""
    out = {}
    addrs = sorted(addrs)
    for i in range(0, len(addrs), 2000):
        chunk = addrs[i:i + 2000]
        r = subprocess.run(["llvm-addr2line", "-f", "-i", "-C", "-a", "-e", elf] + [hex(a) for a in chunk],
                           capture_output=True, text=True, check=True)
        cur, frame = None, []
        for line in r.stdout.splitlines() + ["0x"]:
            if line.startswith("0x"):
                if cur is not None and len(frame) >= 2:
                    fn = frame[0][:90]
                    loc = frame[1].split("/")[-2:]
                    out[cur] = f"{fn} @ {'/'.join(loc)}"
                cur, frame = (int(line, 16) if len(line) > 2 else None), []
            elif len(frame) < 2:
                frame.append(line)
    return out


def by_line(block_lines, elf, stage=None):
    """Instructions per innermost (function, line) of each block's start."""
    blocks = [(va, n * execs) for va, n, execs in blocks_of(block_lines, stage)]
    where = innermost_lines(elf, {a for a, _ in blocks})
    per = collections.Counter()
    for a, n in blocks:
        per[where.get(a, hex(a))] += n
    return per, sum(n for _, n in blocks)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("blocks")
    ap.add_argument("nm")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--stage", help="only this stage: its index, or its name with --log")
    ap.add_argument("--lines", metavar="ELF", help="per innermost function and source line (llvm-addr2line on ELF)")
    ap.add_argument("--log", help="the board's firmware log (its `cycles NAME` lines give the stage order)")
    a = ap.parse_args()
    stage = None
    if a.stage is not None:
        if a.stage.isdigit():
            stage = int(a.stage)
        else:
            sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
            from insn_table import stage_names

            names = stage_names(a.log) if a.log else []
            if a.stage not in names:
                print(f"unknown stage {a.stage!r} (stages in the log: {', '.join(names) or 'none, give --log'})", file=sys.stderr)
                return 2
            stage = names.index(a.stage)
    with open(a.nm) as f:
        syms = load_symbols(f)
    with open(a.blocks) as f:
        per_fn, total = by_line(f, a.lines, stage) if a.lines else profile(f, syms, stage)
    print(f"{total:,} instructions in {len(per_fn)} functions" + ("" if stage is None else f" (stage {a.stage})"))
    for name, n in per_fn.most_common(a.top):
        print(f"{n:>14,} {100.0 * n / max(total, 1):6.2f} %  {name[:150]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
