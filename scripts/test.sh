#!/usr/bin/env bash
# The test command (README): set-up, formatting, lints, then every test (unit and ROS integration
# on private roscores). Usage: scripts/test.sh [extra cargo test args]
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
scripts/setup.sh
# shellcheck source=env.sh
source scripts/env.sh
echo "[test] set-up done at $(date +%T); cargo fmt --check"
cargo fmt --all -- --check
echo "[test] cargo clippy (from $(date +%T))"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "[test] cargo test (from $(date +%T))"
cargo test --workspace --locked --no-fail-fast "$@" 2>&1 | tee target/test-output.txt
# One closing line over all test binaries.
awk '/^test result:/ { p += $4; f += $6; i += $8 } END { printf "%d passed, %d failed, %d skipped\n", p, f, i }' \
  target/test-output.txt
