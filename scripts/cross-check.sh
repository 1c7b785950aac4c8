#!/usr/bin/env bash
# Cross-check: build urs-core and the firmware for three bare-metal targets inside a Debian
# trixie tree (its Rust ships the library source that -Z build-std needs), run the firmware
# under QEMU, and compare its output digests bit-exactly with the host's int8 run.
#
#   scripts/cross-check.sh          set up the tree if missing, build, run, compare
#   scripts/cross-check.sh setup    only set up the tree (idempotent)
#   scripts/cross-check.sh shell    an interactive shell in the tree (repo at /src)
#   scripts/cross-check.sh sizes    text/data/bss of the firmware ELFs (after a build)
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
TARGETS="thumbv7em-none-eabihf thumbv8m.main-none-eabihf riscv32imac-unknown-none-elf"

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
  if [ -f "$STAMP" ]; then log "tree ready at $XROOT"; return 0; fi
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
}

case "${1:-all}" in
  setup) setup; exit 0 ;;
  shell) setup; in_tree "cd /src && exec bash -i" ; exit 0 ;;
esac
