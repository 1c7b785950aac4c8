#!/usr/bin/env python3
"""Per-function executed instructions from the insn_count plugin's `blocks=` output.

    profile.py BLOCKS NM_OUTPUT [--top N]

BLOCKS: `block 0xVADDR INSNS EXECS` lines; NM_OUTPUT: `llvm-nm -n -C --defined-only ELF`
(address, type, name). A block is charged to the function symbol at or below its start
address (the Thumb bit cleared); instructions = INSNS x EXECS. Prints the top functions
with their share of all counted instructions. Standard library only."""

import argparse
import bisect
import collections
import sys


def load_symbols(lines):
    syms = []
    for line in lines:
        parts = line.rstrip("\n").split(" ", 2)
        if len(parts) < 3 or parts[1] not in ("t", "T", "W", "w"):
            continue
        name = parts[2]
        if name.startswith("$"):  # mapping symbols
            continue
        syms.append((int(parts[0], 16) & ~1, name))
    syms.sort()
    return syms


def profile(block_lines, syms):
    addrs = [a for a, _ in syms]
    per_fn = collections.Counter()
    total = 0
    for line in block_lines:
        f = line.split()
        if len(f) != 4 or f[0] != "block":
            continue
        va, n, execs = int(f[1], 16) & ~1, int(f[2]), int(f[3])
        i = bisect.bisect_right(addrs, va) - 1
        name = syms[i][1] if i >= 0 else "?"
        per_fn[name] += n * execs
        total += n * execs
    return per_fn, total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("blocks")
    ap.add_argument("nm")
    ap.add_argument("--top", type=int, default=30)
    a = ap.parse_args()
    with open(a.nm) as f:
        syms = load_symbols(f)
    with open(a.blocks) as f:
        per_fn, total = profile(f, syms)
    print(f"{total:,} instructions in {len(per_fn)} functions")
    for name, n in per_fn.most_common(a.top):
        print(f"{n:>14,} {100.0 * n / max(total, 1):6.2f} %  {name[:150]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
