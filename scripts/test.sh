#!/usr/bin/env bash
# Sets up everything the tests need on a fresh machine (Debian packages, a Python venv) and runs
# every check CI runs: cargo fmt, clippy (-D warnings), cargo test, the loom model, pytest, a short
# chaos run; then lists the skipped tests with their reasons and fails if a test left a
# /dev/shm/syncscan.test-* (or pytest-*) segment behind.
# Usage: scripts/test.sh            (from anywhere; idempotent)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

step() { printf '\n==> %s\n' "$*"; }

# Real data outside the repository (see README "Tests and data"): CI has ../shared beside the
# clone. Tests whose data is missing announce "skipped: <reason>" and log it here.
if [ -z "${SYNCSCAN_TEST_DATA:-}" ] && [ -d "$ROOT/../shared/data" ]; then
  export SYNCSCAN_TEST_DATA="$ROOT/../shared/data"
fi
export SYNCSCAN_SKIP_LOG="${SYNCSCAN_SKIP_LOG:-$(mktemp -t syncscan-skips.XXXXXX)}"
: >"$SYNCSCAN_SKIP_LOG"
# Test segments that exist before the run are someone else's (another suite on this machine).
segments_before=$(ls /dev/shm 2>/dev/null | grep -E '^syncscan\.(test|pytest)-' | sort || true)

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
export PATH="$ROOT/.venv/bin:$PATH"   # maturin's build backend calls the maturin binary
.venv/bin/pip install -q --disable-pip-version-check -r tests/requirements.txt

step "npm: the Foxglove WebSocket client the live-view test uses (tests/js)"
if command -v npm >/dev/null 2>&1; then
  npm ci --prefix tests/js --no-audit --no-fund --loglevel=error
else
  echo "npm not found: tests/test_foxglove.py skips the @foxglove/ws-protocol client" >&2
fi

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo doc (no warnings: broken or private intra-doc links)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace -q

step "cargo test"
cargo test --workspace

step "loom: the Multi-Buffer slot protocol, all interleavings"
RUSTFLAGS="--cfg loom" CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}/loom" \
  cargo test -q --release -p syncscan-shm --test loom

step "Python package (maturin)"
cargo build --workspace --bins   # same feature set as the test build: no rebuild
export SYNCSCAN_BIN="${CARGO_TARGET_DIR:-$ROOT/target}/debug/syncscan"
.venv/bin/pip install -q --disable-pip-version-check "maturin>=1.5,<2" "numpy>=1.21"
# The wheel bundles the syncscan binary; here the debug build above instead of a release build.
SYNCSCAN_WHEEL_BIN="$SYNCSCAN_BIN" .venv/bin/pip install -q --disable-pip-version-check --no-build-isolation ./python

step "Python stub and examples typed (stubtest, mypy --strict)"
.venv/bin/python -m mypy.stubtest syncscan --allowlist python/stubtest-allowlist.txt
.venv/bin/python -m mypy --strict python/examples python/python/syncscan

step "pytest"
.venv/bin/python -m pytest -q tests
.venv/bin/python -m pytest -q python/tests

step "chaos: kill -9 a random component every few seconds (short run)"
# The apps only: a killed recorder or bridge loses the entries published while it is down until
# fifo readers resume by name (see ARCHITECTURE.md, "Recorder restarts"); `scripts/chaos.sh 120`
# kills any component.
scripts/chaos.sh 30 --every 4 --victims surface,view,explore --bin "$SYNCSCAN_BIN"

step "skipped tests"
if [ -s "$SYNCSCAN_SKIP_LOG" ]; then
  sort -u "$SYNCSCAN_SKIP_LOG" | sed 's/^/skipped: /'
else
  echo "none (SYNCSCAN_TEST_DATA=${SYNCSCAN_TEST_DATA:-unset})"
fi

step "no test segment left in /dev/shm"
segments_after=$(ls /dev/shm 2>/dev/null | grep -E '^syncscan\.(test|pytest)-' | sort || true)
left=$(comm -13 <(printf '%s\n' "$segments_before") <(printf '%s\n' "$segments_after") | sed '/^$/d')
if [ -n "$left" ]; then
  echo "tests left these segments behind (remove them with: syncscan clean):" >&2
  printf '  /dev/shm/%s\n' $left >&2
  exit 1
fi
echo "none"
