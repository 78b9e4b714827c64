#!/usr/bin/env bash
# Sets up everything the tests need on a fresh machine (Debian packages, a Python venv) and runs
# every check CI runs: cargo fmt, clippy (-D warnings), cargo test, pytest.
# Usage: scripts/test.sh            (from anywhere; idempotent)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

step() { printf '\n==> %s\n' "$*"; }

step "Debian packages"
APT_PKGS=(pkg-config libclang-dev chromium chromium-driver)
missing=()
for p in "${APT_PKGS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
  else
    echo "missing Debian packages: ${missing[*]} (run as root or install them)" >&2
    exit 1
  fi
fi

step "Rust toolchain"
rustup show active-toolchain >/dev/null
rustup component add rustfmt clippy >/dev/null 2>&1 || true

step "Python venv"
if [ ! -x .venv/bin/python ]; then python3 -m venv .venv; fi
.venv/bin/pip install -q --disable-pip-version-check -r tests/requirements.txt

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test"
cargo test --workspace

step "pytest"
cargo build -p syncscan-cli
SYNCSCAN_BIN="$ROOT/target/debug/syncscan" .venv/bin/python -m pytest -q tests
