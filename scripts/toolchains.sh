#!/usr/bin/env bash
# Installs what scripts/build_fmus.py needs to build every platform's FMU binaries on Linux (rustup
# targets, mingw-w64, llvm, and zig with cargo-zigbuild in .venv), and with --with-wine what
# tests/fmpy/test_platforms.py needs to run the Windows build. Idempotent: only checks when all is there.
#   scripts/toolchains.sh [--host-only] [--with-wine]
# --host-only: only what a host build needs (llvm, for llvm-strip).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
host_only=0
wine=0
for arg in "$@"; do
  case "$arg" in
    --host-only) host_only=1 ;;
    --with-wine) wine=1 ;;
    *) echo "usage: $0 [--host-only] [--with-wine]" >&2; exit 2 ;;
  esac
done

# Debian packages, each with a file that only it provides.
missing=()
compgen -G "/usr/lib/llvm-*/bin/llvm-lipo" >/dev/null || missing+=(llvm)
if [ "$host_only" = 0 ]; then
  command -v x86_64-w64-mingw32-gcc >/dev/null || missing+=(gcc-mingw-w64-x86-64)
fi
if [ "$wine" = 1 ]; then
  [ -x /usr/lib/wine/wine64 ] || missing+=(wine64)
fi
if [ "${#missing[@]}" -gt 0 ]; then
  echo "== installing ${missing[*]} (Debian)"
  apt-get -o DPkg::Lock::Timeout=600 update -qq
  DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq \
    --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ "$host_only" = 0 ]; then
  # The Rust standard libraries of the cross targets (the host's is always there).
  want=(x86_64-pc-windows-gnu x86_64-apple-darwin aarch64-apple-darwin)
  have="$(rustup target list --installed)"
  add=()
  for t in "${want[@]}"; do
    grep -qx "$t" <<<"$have" || add+=("$t")
  done
  if [ "${#add[@]}" -gt 0 ]; then
    echo "== rustup target add ${add[*]}"
    rustup target add "${add[@]}"
  fi
  # zig and cargo-zigbuild are pinned in scripts/requirements.txt.
  source "$ROOT/scripts/venv.sh"
  "$(dirname "$PY")/cargo-zigbuild" --version >/dev/null
  "$PY" -m ziglang version >/dev/null
fi
