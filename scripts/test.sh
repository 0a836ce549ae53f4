#!/usr/bin/env bash
# The test command (README): set-up, formatting, lints, then every test (unit and ROS integration
# on private roscores). Usage: scripts/test.sh [test binary args, e.g. a name filter]
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
scripts/setup.sh
# shellcheck source=env.sh
source scripts/env.sh
echo "[test] cargo fmt --check"
cargo fmt --all -- --check
echo "[test] cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "[test] cargo test"
doc_status=0
cargo test --workspace --locked --no-fail-fast --doc -- "$@" 2>&1 | tee target/test-output.txt ||
  doc_status=$?
# Every test binary built once, with the workspace's features; scripts/run_tests.py runs them as
# cargo test would, vln_cli's (real-time ROS evaluations) beside the rest.
cargo test --workspace --locked --no-run --message-format=json > target/test-binaries.json
run_status=0
python3 scripts/run_tests.py target/test-binaries.json "$@" 2>&1 | tee -a target/test-output.txt ||
  run_status=$?
# One closing line over all test binaries.
awk '/^test result:/ { p += $4; f += $6; i += $8 } END { printf "%d passed, %d failed, %d skipped\n", p, f, i }' \
  target/test-output.txt
[ "$doc_status" -eq 0 ] && [ "$run_status" -eq 0 ]
