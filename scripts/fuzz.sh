#!/usr/bin/env bash
# Runs the fuzz targets (fuzz/fuzz_targets/, vln_fuzz's functions) under libFuzzer with
# AddressSanitizer, each for SECONDS (default 60), from the committed corpus (fuzz/corpus/TARGET/,
# which grows with what libFuzzer finds new). A crash stops the script with the input in
# fuzz/artifacts/TARGET/; once fixed, copy it to fuzz/regressions/TARGET/ (cargo test replays it).
# Logs and final statistics: target/fuzz/TARGET.log. VLN_FUZZ_SANITIZER=none builds without
# AddressSanitizer (faster to build and run; CI's bounded runs use it).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]
#        scripts/fuzz.sh --build-only   (builds every target, runs none: .ci/run builds them at idle
#                                        CPU priority while the tests run)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
build_only=0
if [[ "${1:-}" == "--build-only" ]]; then
  build_only=1
  shift
fi
seconds="${1:-60}"
shift || true
if [[ $# -gt 0 ]]; then
  targets=("$@")
else
  mapfile -t targets < <(sed -n 's/^name = "\(.*\)"$/\1/p' fuzz/Cargo.toml | grep -v vln_fuzz_targets)
fi
if ! command -v cargo-fuzz >/dev/null; then
  echo "[fuzz] installing cargo-fuzz"
  cargo install cargo-fuzz --version 0.13.2 --locked
fi
if ((build_only)); then
  cd fuzz
  RUSTC_BOOTSTRAP=1 cargo fuzz build --sanitizer "${VLN_FUZZ_SANITIZER:-address}"
  exit 0
fi
# The seeds are committed; regenerating them checks they still build.
cargo run -q -p vln_fuzz --example seed_corpus
mkdir -p target/fuzz
# cargo fuzz passes -Z sanitizer flags: the stable toolchain takes them with RUSTC_BOOTSTRAP.
export RUSTC_BOOTSTRAP=1
cd fuzz

for t in "${targets[@]}"; do
  mkdir -p "corpus/$t"
  echo "[fuzz] $t for ${seconds} s"
  # -rss_limit_mb: an input that makes a parser allocate gigabytes is a crash.
  if ! cargo fuzz run --sanitizer "${VLN_FUZZ_SANITIZER:-address}" "$t" "corpus/$t" -- -max_total_time="$seconds" -rss_limit_mb=2048 \
      -max_len=262144 -timeout=10 -print_final_stats=1 >"../target/fuzz/$t.log" 2>&1; then
    tail -40 "../target/fuzz/$t.log"
    echo "[fuzz] $t FAILED: input in fuzz/artifacts/$t/"
    exit 1
  fi
  grep -E 'stat::number_of_executed_units|stat::new_units_added|stat::peak_rss_mb' "../target/fuzz/$t.log" \
    | sed "s/^/[fuzz] $t /" || true
done
