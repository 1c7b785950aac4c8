#!/usr/bin/env bash
# Cross-check: build urs-core and the firmware for three bare-metal targets inside a Debian
# trixie tree (its Rust ships the library source that -Z build-std needs), run the firmware
# under QEMU, and compare its output digests bit-exactly with the host's int8 run.
#
#   scripts/cross-check.sh          set up the tree if missing, build, run, compare
#   scripts/cross-check.sh setup    only set up the tree (idempotent)
#   scripts/cross-check.sh shell    an interactive shell in the tree (repo at /src)
#   scripts/cross-check.sh sizes    text/data/bss of the firmware ELFs (after a build)
#   scripts/cross-check.sh qvga     only the QVGA frame (issue #12): host digest, build the
#                                   thumbv7em and riscv32 firmware with --features qvga,
#                                   run it on mps2-an500, mps2-an386 and virt, compare
#   scripts/cross-check.sh fp-check [ELF...]   the no-floating-point check alone, on the
#                                   built ELFs (or the given ones; llvm-nm / llvm-objdump
#                                   on the host)
#   scripts/cross-check.sh insn-count   build the firmware and the QEMU instruction-count
#                                   plugin (scripts/qemu-insn-count), run all four boards
#                                   with it and write the table into docs/PERFORMANCE.md;
#                                   the no-floating-point check runs on the same ELFs
#   scripts/cross-check.sh insn-profile [TARGET BOARD]   per-function executed instructions
#                                   of the frame on one board (default the M4, an386),
#                                   from the plugin's per-block counts (after insn-count);
#                                   STAGE=gru4 (a firmware stage name) profiles one stage;
#                                   LINES=1 per inlined function and source line
#   scripts/cross-check.sh insn-count-qvga   the instruction count of the QVGA firmware
#                                   (320x240) on the boards with its RAM (M4, M7, RV32)
#
# The tree lives outside the repo (URS_XROOT, default /opt/urs-xroot); its build output goes
# to target/xroot. Every command in the tree runs in a private mount namespace, so no bind
# mount outlives it (a stale bind mount under the tree would make `rm -rf` of the tree
# delete host files). Needs root, debootstrap (installed with apt-get when missing), network
# access to the Debian mirror and crates.io.
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
XROOT="${URS_XROOT:-/opt/urs-xroot}"
TIMEOUT_QEMU="${URS_QEMU_TIMEOUT:-120}"
PKGS="rustc-web cargo-web rust-web-src lld qemu-system-arm qemu-system-riscv ca-certificates"
STAMP="$XROOT/.urs-xroot-ready"
# URS_TARGETS / URS_BOARDS narrow insn-count to some targets and boards (experiments;
# the table it writes then has only those boards).
TARGETS="${URS_TARGETS:-thumbv7em-none-eabihf thumbv8m.main-none-eabihf riscv32imac-unknown-none-elf}"

log() { echo "[cross-check] $*" >&2; }

mirror() {
  local m
  m=$(grep -hs '^URIs:' /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '{print $2}' \
        | grep -v -e security -e nodesource | grep '/debian/\?$' | head -n1 || true)
  if [ -z "$m" ]; then
    m=$(grep -hs '^deb ' /etc/apt/sources.list 2>/dev/null | awk '{print $2}' | grep -v security | head -n1 || true)
  fi
  echo "${m:-http://deb.debian.org/debian}"
}

# in_tree CMD...: runs CMD with bash -c inside the tree, in a private mount namespace with
# /proc, /dev and the repo (at /src) mounted; the mounts vanish with the namespace.
in_tree() {
  unshare --mount --propagation private -- /bin/bash -s "$XROOT" "$REPO" "$*" <<'NS'
set -e
R="$1"; P="$2"; C="$3"
mount -t proc proc "$R/proc"
mount --rbind /dev "$R/dev"
mkdir -p "$R/src"
mount --bind "$P" "$R/src"
exec chroot "$R" /usr/bin/env -i HOME=/root TERM="${TERM:-dumb}" \
  PATH=/root/.local/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  LANG=C.UTF-8 /bin/bash -c "$C"
NS
}

setup() {
  if [ -f "$STAMP" ]; then plugin_deps; log "tree ready at $XROOT"; return 0; fi
  command -v debootstrap >/dev/null || { log "installing debootstrap"; apt-get update -qq && apt-get install -y -qq debootstrap >/dev/null; }
  if [ ! -x "$XROOT/usr/bin/apt-get" ] || [ ! -f "$XROOT/.urs-debootstrap-done" ]; then
    local m; m=$(mirror)
    log "debootstrap trixie into $XROOT from $m"
    mkdir -p "$XROOT"
    unshare --mount --propagation private -- debootstrap --variant=minbase trixie "$XROOT" "$m" >"${XROOT%/}.debootstrap.log" 2>&1 \
      || { log "debootstrap failed; see ${XROOT%/}.debootstrap.log"; return 1; }
    touch "$XROOT/.urs-debootstrap-done"
  fi
  # The host's extra CA certificates (crates.io is reached through them here).
  mkdir -p "$XROOT/usr/local/share/ca-certificates"
  cp -f /usr/local/share/ca-certificates/*.crt "$XROOT/usr/local/share/ca-certificates/" 2>/dev/null || true
  cp -f /etc/resolv.conf "$XROOT/etc/resolv.conf" 2>/dev/null || true
  log "installing $PKGS in the tree"
  in_tree "export DEBIAN_FRONTEND=noninteractive; apt-get update -qq && apt-get install -y -qq --no-install-recommends $PKGS >/dev/null && update-ca-certificates >/dev/null \
    && mkdir -p /root/.local/bin && ln -sf /usr/bin/lld /root/.local/bin/rust-lld && rustc --version && cargo --version"
  touch "$STAMP"
  log "tree ready at $XROOT"
  plugin_deps
}

# plugin_deps: what the instruction-count plugin needs in the tree (idempotent): a C
# compiler and glib's headers, and QEMU's plugin header. No Debian trixie binary package
# ships `qemu-plugin.h` (the qemu source package builds none with headers), so it is taken
# from the source package of the tree's own QEMU version (`apt-get source`, deb-src of the
# tree's mirror), which is the header that QEMU binary was built with.
PLUGIN_PKGS="gcc libc6-dev libglib2.0-dev pkgconf xz-utils"
plugin_deps() {
  in_tree 'set -e
    v=$(dpkg-query -W -f="\${Version}" qemu-system-arm); up=${v#*:}; up=${up%%+*}; up=${up%%-*}
    hdr=/usr/local/include/qemu-$up/qemu-plugin.h
    if [ -f "$hdr" ] && pkg-config --exists glib-2.0 && command -v gcc >/dev/null; then exit 0; fi
    export DEBIAN_FRONTEND=noninteractive
    m=$(awk "/^deb /{print \$2; exit}" /etc/apt/sources.list)
    echo "deb-src $m trixie main" > /etc/apt/sources.list.d/urs-qemu-src.list
    apt-get update -qq && apt-get install -y -qq --no-install-recommends '"$PLUGIN_PKGS"' >/dev/null
    mkdir -p /var/cache/urs-qemu-src && cd /var/cache/urs-qemu-src
    ls qemu_"$up"*.orig.tar.* >/dev/null 2>&1 || apt-get source --download-only -qq "qemu=$v" 2>&1 | grep -v "unsandboxed" || true
    mkdir -p "$(dirname "$hdr")"
    tar -xf qemu_"$up"*.orig.tar.* -O "qemu-$up/include/qemu/qemu-plugin.h" > "$hdr.tmp" && mv "$hdr.tmp" "$hdr"
    echo "qemu-plugin.h of QEMU $up at $hdr"' >&2
}

# ---------------------------------------------------------------------------------------
BUILD_STD="-Z build-std=core -Z build-std-features=compiler-builtins-mem"
TREE_ENV="export CARGO_TARGET_DIR=/src/target/xroot RUSTC_BOOTSTRAP=1 CARGO_TERM_COLOR=never"
# opt_flags TARGET: the mps3-an547 (thumbv8m.main) has 512 KiB of code memory (ITCM) for
# code and the 334 KiB model. The M55 is built for its own CPU (`target-cpu=cortex-m55`:
# the DSP extension, so the SMLAD kernels, and MVE for LLVM's vectoriser); the generic
# thumbv8m.main baseline has neither. Firmware frame, same digests throughout: baseline at
# opt-level "s" 530.9 M instructions; cortex-m55 at "s" 361.5 M (485 928 B of text);
# cortex-m55 at the firmware's opt-level 2 258.0 M (520 456 B then; 522 184 B after session 7, 2 104 B of ITCM left, so
# URS_M55_OPT=s is the fallback when the code or the model grows). The mps2 boards (4 MiB)
# and virt (16 MiB) use the firmware profile's opt-level 2 as it is.
# URS_M55_RUSTFLAGS (a quoted, comma-separated TOML list) and URS_M55_OPT replace the
# flags and the opt-level, for experiments.
# `--cfg urs_mve` selects the Helium im2col kernel (Simd::Helium, core/src/kernels/int8/helium.rs).
M55_RUSTFLAGS=${URS_M55_RUSTFLAGS:-'"-C","target-cpu=cortex-m55","--cfg","urs_mve"'}
M55_OPT=${URS_M55_OPT:-2}; case "$M55_OPT" in s|z) M55_OPT="\"$M55_OPT\"" ;; esac
opt_flags() { case "$1" in thumbv8m*) echo "--config 'profile.release.package.urs-core.opt-level=$M55_OPT' --config 'target.thumbv8m.main-none-eabihf.rustflags=[$M55_RUSTFLAGS]'" ;; esac; }
LOGS="$REPO/target/xroot/cross-check"
PASS=0; FAIL=0
check() { # check NAME OK(0|1) DETAIL
  if [ "$2" = 0 ]; then PASS=$((PASS + 1)); echo "PASS $1${3:+: $3}"; else FAIL=$((FAIL + 1)); echo "FAIL $1${3:+: $3}"; fi
}
elf() { echo "$REPO/target/xroot/$1/release/urs-firmware"; }
# The QVGA firmware (--features qvga): built into the same target dir, then copied aside,
# since both variants are the one binary `urs-firmware`.
QVGA_TARGETS="thumbv7em-none-eabihf riscv32imac-unknown-none-elf"
qvga_elf() { echo "$REPO/target/xroot/$1/release/urs-firmware-qvga"; }

# build TARGET: the firmware (release; urs-core without default features, linked), and
# urs-core with defmt (cargo check; URS_CROSS_FULL=1 for a full build of both variants).
build_target() {
  local t="$1" log="$LOGS/build-$1.log" rc=0
  in_tree "$TREE_ENV; cd /src/firmware && timeout 1200 cargo build --release --target $t $BUILD_STD $(opt_flags "$t")" >"$log" 2>&1 || rc=1
  check "build firmware $t" $rc "$( [ $rc = 0 ] && echo "$(du -b "$(elf "$t")" | cut -f1) bytes ELF" || echo "see $log")"
  local verb=check; [ "${URS_CROSS_FULL:-0}" = 1 ] && verb=build
  rc=0; log="$LOGS/core-$t.log"
  in_tree "$TREE_ENV; cd /src && timeout 1200 cargo $verb -p urs-core --no-default-features --target $t $BUILD_STD \
    && timeout 1200 cargo $verb -p urs-core --features defmt --target $t $BUILD_STD" >"$log" 2>&1 || rc=1
  check "urs-core $t (no default features; defmt)" $rc "cargo $verb$( [ $rc = 0 ] || echo ", see $log")"
}

# build_qvga TARGET: the QVGA firmware (--features qvga), copied to urs-firmware-qvga; then
# the default build again, so that `urs-firmware` is the 96x64 one (cargo re-links it from
# its cached artifact: nothing recompiles).
build_qvga() {
  local t="$1" log="$LOGS/build-qvga-$1.log" rc=0 rel="/src/target/xroot/$1/release"
  rm -f "$(qvga_elf "$t")"
  in_tree "$TREE_ENV; cd /src/firmware && timeout 1200 cargo build --release --features qvga --target $t $BUILD_STD $(opt_flags "$t") \
    && cp $rel/urs-firmware $rel/urs-firmware-qvga && rm -f $rel/urs-firmware" >"$log" 2>&1 || rc=1
  check "build QVGA firmware $t (--features qvga)" $rc "$( [ $rc = 0 ] && echo "$(du -b "$(qvga_elf "$t")" | cut -f1) bytes ELF" || echo "see $log")"
  in_tree "$TREE_ENV; cd /src/firmware && timeout 1200 cargo build --release --target $t $BUILD_STD $(opt_flags "$t")" >>"$log" 2>&1 || true
}

# host_digest W H DIR: the host's int8 digest of the pair in DIR (empty on failure).
host_digest() {
  local out
  out=$(cd "$REPO" && cargo run --release -q -p host-sim --example firmware_digest -- digest models/default.int8.urs "$3" "$1" "$2" 2>>"$LOGS/host.log") || return 0
  echo "$out" | sed -nE 's/^digest (disp=[0-9a-f]+ unc=[0-9a-f]+).*/\1/p'
}

# run TARGET BOARD [ELF WANT LABEL]: the firmware under QEMU; its digest must equal the
# host's (WANT, default HOST_DIGEST).
run_target() {
  local t="$1" board="$2" qemu rc=0
  local e="${3:-$(elf "$t")}" want="${4:-$HOST_DIGEST}" label="${5:-}"
  local out="$LOGS/run-$1-$2${label:+-$label}.log" name="run ${label:+$label }$t on $board"
  if [ ! -f "$e" ]; then check "$name" 1 "no ELF (build failed)"; return; fi
  case "$t" in
    riscv32*) qemu="qemu-system-riscv32 -M $board -bios none" ;;
    *) qemu="qemu-system-arm -M $board" ;;
  esac
  in_tree "cd /src && timeout $TIMEOUT_QEMU $qemu -display none -serial none -monitor none \
    -semihosting-config enable=on,target=native -kernel ${e#"$REPO"/}" >"$out" 2>&1 || rc=$?
  local got; got=$(grep -m1 '^digest ' "$out" | sed -E 's/^digest (disp=[0-9a-f]+ unc=[0-9a-f]+).*/\1/' || true)
  if [ "$rc" = 0 ] && [ -n "$got" ] && [ "$got" = "$want" ]; then
    check "$name" 0 "$got (= host), exit 0"
  else
    check "$name" 1 "exit $rc, got '${got:-no digest}', host '$want'; see $out"
  fi
}

# qvga: the QVGA frame alone (issue #12 deliverable 5): host digest, build, run on the mps2
# boards (an500 M7, an386 M4F: one map, link/mps2-memory.x), compare. The an547's
# 512 KiB ITCM cannot hold code + model + the 150 KiB pair (no QVGA map for it); RISC-V virt
# runs it with its usual map (16 of its 128 MiB).
QVGA_BOARDS="thumbv7em-none-eabihf:mps2-an500 thumbv7em-none-eabihf:mps2-an386 riscv32imac-unknown-none-elf:virt"
qvga_runs() {
  QVGA_DIGEST=$(host_digest 320 240 firmware/data/qvga)
  check "host x86-64 reference digest, QVGA 320x240" "$([ -n "$QVGA_DIGEST" ] && echo 0 || echo 1)" "${QVGA_DIGEST:-see $LOGS/host.log}"
  local tb t
  for tb in $QVGA_BOARDS; do
    t=${tb%%:*}
    run_target "$t" "${tb#*:}" "$(qvga_elf "$t")" "$QVGA_DIGEST" qvga
  done
}

qvga_only() {
  local t0=$SECONDS t
  setup
  mkdir -p "$LOGS"
  for t in $QVGA_TARGETS; do build_qvga "$t"; done
  qvga_runs
  log "done in $((SECONDS - t0)) s; logs in $LOGS"
  echo "$PASS passed, $FAIL failed"
  [ "$FAIL" = 0 ]
}

# fp_check ELF TARGET: the int8 firmware is integer-only where it matters.
#  1. It links no floating-point helper at all (soft-float `__addsf3`, `__aeabi_dmul`, …, or
#     the double-precision ones a single-precision FPU would need): nothing in the int8 path,
#     creation included, computes in floating point (multipliers are derived from the blob's
#     f32 scales exactly in integers, `urs_core::quant::exact`).
#  2. No function outside the engine's creation-time code contains an FPU instruction (ARM
#     `v*`; RV32IMAC has none). Creation may still move f32 site scales through FPU
#     registers (they are fields of QParams) — `run` and every kernel may not.
#     On thumbv8m.main (Cortex-M55, Helium) Helium's integer instructions and integer
#     spills to s/d registers are allowed: the rule is in scripts/fp_insn.awk.
FP_HELPERS='^__(aeabi_(d|f|i2|ui2|l2|ul2)[a-z0-9]*|(add|sub|mul|div|neg|eq|ne|lt|le|gt|ge|unord|cmp)[sdt]f[23]|(fix|fixuns)[sdt]f[sdt]i|float(un)?[sdt]i[sdt]f|(extend|trunc)[sdth]f[sdth]f2|powi[sdt]f2)$'
# (`with_band_rows` is the constructor `new` delegates to since the banded schedule: it
# moves the blob's f32 site scales like `new` did, vldr/vstr/vmov only.)
# (a demangler may print an inherent method as `<urs_core::…::Type>::new`: hence `>?`)
FP_CREATION='urs_core::(engine::int8::(Int8Engine.*::(new|with_band_rows)|prepare|prepare_conv|site_params|lut|disp_of|ex|Requant>?::new|DispQuant>?::new|DispDequant>?::new)|config::(Config>?::validate|in_range)|kernels::int8::(elementwise::(AddParams|MulParams)>?::new(_sub)?|correlation::CorrQuant>?::new)|quant::(exact|affine::QParams>?::validate))'
fp_check() {
  local e="$1" t="$2" nm objdump
  nm=$(command -v llvm-nm || true); objdump=$(command -v llvm-objdump || true)
  if [ -z "$nm" ] || [ -z "$objdump" ]; then check "no FP in the int8 firmware ($t)" 1 "llvm-nm / llvm-objdump not on the host"; return; fi
  if [ ! -f "$e" ]; then check "no FP in the int8 firmware ($t)" 1 "no ELF ($e)"; return; fi
  local helpers bad
  helpers=$("$nm" "$e" | awk '{print $NF}' | grep -E "$FP_HELPERS" | sort -u | tr '\n' ' ' || true)
  check "int8 firmware links no FP helper ($t)" "$([ -z "$helpers" ] && echo 0 || echo 1)" "${helpers:-none of __aeabi_[df]*, __*[sd]f[23], __fix*, __float*, __extend*, __trunc*}"
  # Functions (mapping symbols $t/$a/$d/$x skipped) with an FPU instruction or an FP-helper call.
  local mve=""; case "$t" in thumbv8m*) mve=1 ;; esac
  bad=$("$objdump" -d -C --no-show-raw-insn "$e" | awk -v helpers="$FP_HELPERS" -v mve="$mve" -f "$REPO/scripts/fp_insn.awk" \
    | sort -u | grep -vE "$FP_CREATION" | grep -vE "$FP_HELPERS" | head -n 20 | tr '\n' ';' || true)
  check "int8 run code has no FPU instruction ($t)" "$([ -z "$bad" ] && echo 0 || echo 1)" "${bad:-only creation-time functions touch FPU registers}"
}

fp_check_all() {
  local t
  if [ "$#" -gt 0 ]; then
    for e in "$@"; do fp_check "$e" "$(basename "$(dirname "$(dirname "$e")")")"; done
  else
    for t in $TARGETS; do fp_check "$(elf "$t")" "$t"; done
  fi
}

# sizes: per target, text (code + read-only data + the model, in flash), data (initialised
# RAM), bss (zeroed RAM: arena, outputs), from the ELF's sections (llvm-size -A on the host).
sizes() {
  local tool; tool=$(command -v llvm-size || true)
  [ -n "$tool" ] || { echo "llvm-size not found on the host: no sizes"; return 0; }
  printf '%-36s %8s %8s %8s %9s\n' target text data bss "model"
  local e t
  for e in $(for t in $TARGETS; do elf "$t"; done) $(for t in $QVGA_TARGETS; do qvga_elf "$t"; done); do
    [ -f "$e" ] || continue
    t=$(basename "$(dirname "$(dirname "$e")")"); [ "$(basename "$e")" = urs-firmware-qvga ] && t="$t (qvga)"
    "$tool" -A "$e" | awk -v t="$t" -v m="$(stat -c %s "$REPO/models/default.int8.urs")" '
      $1 ~ /^\.(vector_table|text|init|rodata|gnu\.sgstubs)/ { text += $2 }
      $1 ~ /^\.data/ { data += $2 }
      $1 ~ /^\.(bss|uninit)/ { bss += $2 }
      END { printf "%-36s %8d %8d %8d %9d\n", t, text, data, bss, m }'
  done
}

all() {
  local t0=$SECONDS
  setup
  mkdir -p "$LOGS"
  local w h
  w=$(sed -nE 's/^pub const WIDTH: usize = ([0-9]+);/\1/p' "$REPO/firmware/src/lib.rs")
  h=$(sed -nE 's/^pub const HEIGHT: usize = ([0-9]+);/\1/p' "$REPO/firmware/src/lib.rs")
  log "host reference: int8 engine, models/default.int8.urs, firmware/data ${w}x${h}"
  HOST_DIGEST=""
  local hout
  if hout=$(cd "$REPO" && cargo run --release -q -p host-sim --example firmware_digest -- digest models/default.int8.urs firmware/data "$w" "$h" 2>"$LOGS/host.log"); then
    HOST_DIGEST=$(echo "$hout" | sed -nE 's/^digest (disp=[0-9a-f]+ unc=[0-9a-f]+).*/\1/p')
  fi
  check "host x86-64 reference digest" "$([ -n "$HOST_DIGEST" ] && echo 0 || echo 1)" "${hout:-see $LOGS/host.log}"
  for t in $TARGETS; do
    log "building $t"
    build_target "$t"
  done
  for t in $QVGA_TARGETS; do
    log "building $t (qvga)"
    build_qvga "$t"
  done
  run_target thumbv7em-none-eabihf mps2-an386
  run_target thumbv7em-none-eabihf mps2-an500
  run_target thumbv8m.main-none-eabihf mps3-an547
  run_target riscv32imac-unknown-none-elf virt
  qvga_runs
  fp_check_all
  for t in $QVGA_TARGETS; do fp_check "$(qvga_elf "$t")" "$t qvga"; done
  echo "== sizes (text data bss, bytes)"
  sizes
  log "done in $((SECONDS - t0)) s; logs in $LOGS"
  echo "$PASS passed, $FAIL failed"
  [ "$FAIL" = 0 ]
}

# ---------------------------------------------------------------------------------------
# insn-count: executed instructions per frame and per stage on every board, from the QEMU
# plugin (instructions, not time: QEMU is not cycle-accurate).
INSN="$REPO/target/xroot/insn-count"
BOARDS="${URS_BOARDS:-thumbv7em-none-eabihf:mps2-an386 thumbv7em-none-eabihf:mps2-an500 thumbv8m.main-none-eabihf:mps3-an547 riscv32imac-unknown-none-elf:virt}"
# insn_profile [TARGET BOARD]: per-function executed instructions of the firmware frame on
# one board (default thumbv7em on mps2-an386), from the plugin's per-block counts; the ELF
# must have been built (insn-count or the cross-check). Prints the top functions.
insn_profile() {
  local t="${1:-thumbv7em-none-eabihf}" board="${2:-mps2-an386}" qemu addr nm
  setup
  mkdir -p "$INSN"
  nm=$(command -v llvm-nm || true)
  [ -n "$nm" ] || { echo "llvm-nm not on the host"; return 1; }
  [ -f "$INSN/libinsn_count.so" ] || { echo "build the plugin first: scripts/cross-check.sh insn-count"; return 1; }
  addr=$("$nm" "$(elf "$t")" | awk '$3 == "urs_insn_mark" {print $1; exit}')
  case "$t" in
    riscv32*) qemu="qemu-system-riscv32 -M $board -bios none" ;;
    *) qemu="qemu-system-arm -M $board" ;;
  esac
  in_tree "cd /src && timeout $((TIMEOUT_QEMU * 10)) $qemu -display none -serial none -monitor none \
    -semihosting-config enable=on,target=native \
    -plugin target/xroot/insn-count/libinsn_count.so,mark=0x$addr,out=target/xroot/insn-count/$board.profile.txt,blocks=target/xroot/insn-count/$board.blocks \
    -kernel target/xroot/$t/release/urs-firmware" >"$INSN/$board.profile.log" 2>&1 || { echo "QEMU failed: $INSN/$board.profile.log"; return 1; }
  "$nm" -n -C --defined-only "$(elf "$t")" > "$INSN/$t.nm"
  python3 "$REPO/scripts/qemu-insn-count/profile.py" "$INSN/$board.blocks" "$INSN/$t.nm" --top "${TOP:-30}" \
    ${STAGE:+--stage "$STAGE" --log "$INSN/$board.log"} ${LINES:+--lines "$(elf "$t")"}
}

# build_plugin: the instruction-count plugin, against the tree's own QEMU headers.
build_plugin() {
  local rc=0
  in_tree 'cd /src && v=$(dpkg-query -W -f="\${Version}" qemu-system-arm); up=${v#*:}; up=${up%%+*}; up=${up%%-*}
    gcc -O2 -Wall -Wextra -shared -fPIC -I/usr/local/include/qemu-$up $(pkg-config --cflags glib-2.0) \
      -o target/xroot/insn-count/libinsn_count.so scripts/qemu-insn-count/insn_count.c $(pkg-config --libs glib-2.0)' \
    >"$LOGS/insn-plugin.log" 2>&1 || rc=1
  check "build the instruction-count plugin" $rc "$( [ $rc = 0 ] && echo "target/xroot/insn-count/libinsn_count.so" || echo "see $LOGS/insn-plugin.log")"
  return $rc
}

# count_board TARGET BOARD ELF DIR: one firmware run under the plugin; DIR/BOARD.{txt,log}.
count_board() {
  local t="$1" board="$2" e="$3" dir="$4" rc=0 nm addr qemu got run
  rm -f "$dir/$board.txt"
  if [ ! -f "$e" ]; then check "count $t on $board" 1 "no ELF"; return; fi
  nm=$(command -v llvm-nm || true)
  if [ -n "$nm" ]; then addr=$("$nm" "$e" | awk '$3 == "urs_insn_mark" {print $1; exit}')
  else addr=$(in_tree "nm /src/${e#"$REPO"/}" | awk '$3 == "urs_insn_mark" {print $1; exit}'); fi
  if [ -z "$addr" ]; then check "count $t on $board" 1 "no urs_insn_mark symbol in $e"; return; fi
  case "$t" in
    riscv32*) qemu="qemu-system-riscv32 -M $board -bios none" ;;
    *) qemu="qemu-system-arm -M $board" ;;
  esac
  in_tree "cd /src && timeout $((TIMEOUT_QEMU * 3)) $qemu -display none -serial none -monitor none \
    -semihosting-config enable=on,target=native \
    -plugin target/xroot/insn-count/libinsn_count.so,mark=0x$addr,out=${dir#"$REPO"/}/$board.txt \
    -kernel ${e#"$REPO"/}" >"$dir/$board.log" 2>&1 || rc=$?
  got=$(grep -m1 '^digest ' "$dir/$board.log" | sed -E 's/^digest (disp=[0-9a-f]+ unc=[0-9a-f]+).*/\1/' || true)
  run=$(awk '$1 == "insn" && $2 == "run" {print $3}' "$dir/$board.txt" 2>/dev/null || true)
  check "count $t on $board" "$([ "$rc" = 0 ] && [ -n "$run" ] && [ -n "$got" ] && echo 0 || echo 1)" \
    "exit $rc, ${got:-no digest}, ${run:-no} instructions in the run; $dir/$board.{txt,log}"
}

# insn_table DIR WIDTH HEIGHT BOARDS BLOCK: host-sim's executed MACs at the frame size, then
# the table into docs/PERFORMANCE.md's BLOCK.
insn_table() {
  local rc=0
  (cd "$REPO" && cargo run --release -q -p host-sim -- info --model models/default.int8.urs \
     --width "$2" --height "$3" --json >"$1/info.json") \
    && python3 "$REPO/scripts/qemu-insn-count/insn_table.py" --dir "$1" --info "$1/info.json" \
         --boards "$4" --doc "$REPO/docs/PERFORMANCE.md" --block "$5" --command "scripts/cross-check.sh $6" || rc=1
  check "write the $5 table into docs/PERFORMANCE.md" $rc ""
}

insn_count() {
  local t0=$SECONDS t tb rc
  setup
  mkdir -p "$LOGS" "$INSN"
  build_plugin || { echo "$PASS passed, $FAIL failed"; return 1; }
  for t in $TARGETS; do
    rc=0
    in_tree "$TREE_ENV; cd /src/firmware && timeout 1200 cargo build --release --target $t $BUILD_STD $(opt_flags "$t")" >"$LOGS/build-$t.log" 2>&1 || rc=1
    check "build firmware $t" $rc "$( [ $rc = 0 ] || echo "see $LOGS/build-$t.log")"
  done
  for tb in $BOARDS; do count_board "${tb%%:*}" "${tb#*:}" "$(elf "${tb%%:*}")" "$INSN"; done
  # The integer-only rule on the same ELFs (seconds): a kernel change can move FP register
  # traffic into run code by inlining, which only the full cross-check would otherwise see.
  for t in $TARGETS; do fp_check "$(elf "$t")" "$t"; done
  insn_table "$INSN" "$(sed -nE 's/^pub const WIDTH: usize = ([0-9]+);/\1/p' "$REPO/firmware/src/lib.rs")" \
    "$(sed -nE 's/^pub const HEIGHT: usize = ([0-9]+);/\1/p' "$REPO/firmware/src/lib.rs")" "$BOARDS" insn-table insn-count
  log "done in $((SECONDS - t0)) s"
  echo "$PASS passed, $FAIL failed"
  [ "$FAIL" = 0 ]
}

# insn_count_qvga: the same count for the QVGA firmware (320×240, --features qvga) on the
# boards with the RAM for it, into the insn-table-qvga block: what the 96×64 frame's
# per-call and per-row costs weigh at the product's frame size.
insn_count_qvga() {
  local t0=$SECONDS t tb
  setup
  mkdir -p "$LOGS" "$INSN/qvga"
  build_plugin || { echo "$PASS passed, $FAIL failed"; return 1; }
  for t in $QVGA_TARGETS; do build_qvga "$t"; done
  for tb in $QVGA_BOARDS; do count_board "${tb%%:*}" "${tb#*:}" "$(qvga_elf "${tb%%:*}")" "$INSN/qvga"; done
  for t in $QVGA_TARGETS; do fp_check "$(qvga_elf "$t")" "$t qvga"; done
  insn_table "$INSN/qvga" 320 240 "$QVGA_BOARDS" insn-table-qvga insn-count-qvga
  log "done in $((SECONDS - t0)) s"
  echo "$PASS passed, $FAIL failed"
  [ "$FAIL" = 0 ]
}

case "${1:-all}" in
  all) all ;;
  insn-count) insn_count ;;
  insn-count-qvga) insn_count_qvga ;;
  insn-profile) shift; insn_profile "$@" ;;
  sizes) sizes ;;
  qvga) qvga_only ;;
  fp-check) shift; fp_check_all "$@"; echo "$PASS passed, $FAIL failed"; [ "$FAIL" = 0 ] ;;

  setup) setup ;;
  shell) setup; in_tree "cd /src && exec bash -i" ;;
  *) echo "usage: $0 [all|setup|shell|sizes|qvga|fp-check [ELF...]|insn-count]" >&2; exit 2 ;;
esac
