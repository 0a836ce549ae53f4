#!/usr/bin/env bash
# The real architectures without their weights: exports LSeg's image path (ViT-L/16 + DPT head in
# lang-seg's layout, timm, random weights, 480 x 480) and CLIP ViT-B/32's text tower (open_clip,
# random weights) with the project's own scripts, then runs them through the Rust loaders:
#   1. `vln models check` of both against config/vln_mapper.yaml, letterboxed and in windows,
#   2. `vln map --bag --encoder onnx` on lab_corner.bag (one frame encoded per 3 s of bag time),
#      which must fuse features and ground a label with the real text tower,
#   3. a wrong file (the text tower given as the visual encoder) must fail naming the tensor.
# What it proves and what it cannot (random weights: no semantics; DD-PPO needs habitat-sim, which
# is not on PyPI): README "Models". Usage: scripts/real_models.sh [DIR] (default
# target/real_models; the venv goes to DIR/venv, about 5.6 GB, or
# $VLN_EXPORT_VENV). Needs scripts/setup.sh first. `scripts/real_models.sh --install-only [DIR]` only
# makes the venv (.ci/run does it alongside the build).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
INSTALL_ONLY=0
if [[ "${1:-}" == "--install-only" ]]; then
  INSTALL_ONLY=1
  shift
fi
DIR="$(realpath -m "${1:-target/real_models}")"
log() { printf '[real-models] %s\n' "$*"; }
mkdir -p "$DIR"
PY="${VLN_PYTHON:-$(command -v python3)}"
VENV="${VLN_EXPORT_VENV:-$DIR/venv}"
start=$(date +%s)
if ! "$VENV/bin/python" -c "import torch, timm, open_clip, onnx, onnxruntime" 2>/dev/null; then
  log "installing the export packages into $VENV (models/requirements-export.txt)"
  "$PY" -m venv "$VENV"
  "$VENV/bin/pip" install -q --no-cache-dir -r models/requirements-export.txt
fi
log "packages ready after $(( $(date +%s) - start )) s"
((INSTALL_ONLY)) && exit 0

# shellcheck source=env.sh
source scripts/env.sh
cargo build -q -p vln_cli --bin vln
VLN="${CARGO_TARGET_DIR:-$REPO/target}/debug/vln"

LSEG="$DIR/lseg_random_480.onnx"
CLIP="$DIR/clip_text_random.onnx"
t=$(date +%s)
"$VENV/bin/python" models/export_clip_text.py --random-weights --out "$CLIP" 2>&1 | grep -v Warning
log "CLIP ViT-B/32 text tower exported in $(( $(date +%s) - t )) s ($(du -m "$CLIP" | cut -f1) MB)"
t=$(date +%s)
"$VENV/bin/python" models/export_lseg.py --random-weights --out "$LSEG" 2>&1 | grep -v Warning
log "LSeg ViT-L/16 image path exported in $(( $(date +%s) - t )) s ($(du -m "$LSEG" | cut -f1) MB)"

# Windows run the same graph twice per frame; their placement is tested with a generated model of
# this geometry (crates/vln_nodes/tests/encoder_geometry.rs), so CI checks the letterbox only.
for preprocess in ${VLN_REAL_PREPROCESS:-letterbox}; do
  config="$DIR/mapper_$preprocess.yaml"
  # The repository's mapper config with the exports in place of the real files.
  sed -e "s|model_path: models/lseg_vit_l16_480.onnx|model_path: $LSEG|" \
      -e "s|model_path: models/clip_text_vit_b32.onnx|model_path: $CLIP|" \
      -e "s|preprocess: letterbox|preprocess: $preprocess|" config/vln_mapper.yaml > "$config"
  grep -q "$LSEG" "$config" && grep -q "$CLIP" "$config" && grep -q "preprocess: $preprocess" "$config" \
    || { log "config/vln_mapper.yaml no longer has the lines this script rewrites"; exit 1; }
  log "vln models check ($preprocess)"
  "$VLN" models check --config "$config"
done

log "vln map --bag lab_corner.bag --encoder onnx (letterbox, one frame per 3 s)"
out="$DIR/map"
"$VLN" map --bag tests/data/bags/lab_corner.bag --out "$out" --config "$DIR/mapper_letterbox.yaml" \
  --encoder onnx --features-period-s 3 --where-is chair > "$out.json"
"$PY" - "$out.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
fused, used = s["frames_fused"], s["frames_used"]
print(f"[real-models] vln map: {used} frames mapped, {fused} encoded and fused, "
      f"{s['features_ms_per_frame']:.0f} ms of features per frame, {s['feature_cells']} feature cells, "
      f"{len(s['landmarks']['chair'])} 'chair' clusters (random weights: any answer is noise)")
assert used > 15 and fused == 4, s
assert s["feature_dim"] == 512 and s["feature_cells"] > 0, s
PY

log "a wrong file must fail naming the tensor"
set +e
"$VLN" models check --visual-encoder "$CLIP" > "$DIR/wrong.txt" 2>&1
code=$?
set -e
cat "$DIR/wrong.txt"
[[ "$code" == 2 ]] || { log "expected exit 2 for the text tower given as the visual encoder, got $code"; exit 1; }
grep -q "token_ids" "$DIR/wrong.txt" || { log "the error does not name the tensor token_ids"; exit 1; }
log "done in $(( $(date +%s) - start )) s"
