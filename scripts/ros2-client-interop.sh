#!/usr/bin/env bash
# The ros2-client interop test (tests/ros2-client-interop): ros2-client 0.12.1's zenoh backend
# (an rmw_zenoh implementation others wrote) against `syncscan bridge ros out|in`. A crate of its
# own, outside the workspace, built in target/ros2-interop: ros2-client pulls zenoh with its
# default features (QUIC, WebSocket, ...), a second zenoh build that the workspace does not need.
# Usage: scripts/ros2-client-interop.sh      (builds target/debug/syncscan first)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
cargo build -p syncscan-cli
export SYNCSCAN_BIN="${SYNCSCAN_BIN:-${CARGO_TARGET_DIR:-$ROOT/target}/debug/syncscan}"
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}/ros2-interop" \
  cargo test --manifest-path tests/ros2-client-interop/Cargo.toml -- --test-threads 1
