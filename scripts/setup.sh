#!/usr/bin/env bash
# Installs what tandem needs to build and run, idempotently: a second run with everything in
# place takes about a second. Only the package registries (Debian, PyPI, crates.io) are used.
set -euo pipefail
cd "$(dirname "$0")/.."

DEPS=.deps
MUJOCO_VERSION=3.17.0
MUJOCO_SO_SHA256=23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad
APT_PACKAGES=(build-essential pkg-config python3 python3-pip)

say() { printf 'setup: %s\n' "$*"; }

# 1. Debian packages (skipped when all are installed).
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  say "apt-get install ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# 2. The MuJoCo C library, exactly the version mujoco-rs wraps, from the PyPI wheel.
lib="$DEPS/mujoco/lib/libmujoco.so.$MUJOCO_VERSION"
if ! { [ -f "$lib" ] && echo "$MUJOCO_SO_SHA256  $lib" | sha256sum -c --status; }; then
  say "fetching MuJoCo $MUJOCO_VERSION from PyPI"
  tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.11 \
    --platform manylinux_2_28_x86_64 "mujoco==$MUJOCO_VERSION" -d "$tmp"
  mkdir -p "$DEPS/mujoco/lib"
  python3 - "$tmp" "$lib" <<'PY'
import glob, sys, zipfile
wheel = glob.glob(sys.argv[1] + "/mujoco-*.whl")[0]
with zipfile.ZipFile(wheel) as z, open(sys.argv[2], "wb") as out:
    out.write(z.read("mujoco/libmujoco.so.3.17.0"))
PY
  echo "$MUJOCO_SO_SHA256  $lib" | sha256sum -c --status \
    || { say "checksum mismatch for $lib"; rm -f "$lib"; exit 1; }
fi
ln -sfn "libmujoco.so.$MUJOCO_VERSION" "$DEPS/mujoco/lib/libmujoco.so"
say "ok (MuJoCo $MUJOCO_VERSION in $DEPS/mujoco/lib)"
