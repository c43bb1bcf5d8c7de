#!/usr/bin/env bash
# AITS peer benchmark of bpc (docs/performance.md): builds bench_aits, writes the random-weight paper-size model
# and its ONNX export (both cached in $BUILD), runs the C++ pipelines and component rows at 1 and 2 threads
# (writing bpc's outputs for the exported inputs), then PyTorch eager and ONNX Runtime on the same weights, and
# prints the merged table (ratio = peer / bpc, > 1 means bpc is faster) and the largest output differences.
#   scripts/bench_aits.sh                        # full run (paper + data/model when present)
#   REPS=3 REPS_LONG=1 scripts/bench_aits.sh     # quick end-to-end check
# Env: BUILD (build-bench), JOBS (1), THREADS (1,2), REPS (20), REPS_LONG (5), WARMUP (3), SHIPPED (data/model),
#      PIPELINES (bench_aits / bench_torch rows; default: all), PYTHON (/usr/bin/python3),
#      SKIP_TORCH=1 (no PyTorch), SKIP_ORT=1 (no ONNX export / ONNX Runtime), SKIP_CPP=1 (reuse $BUILD/bench_aits.out),
#      NODE (node), NPM (npm).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build-bench}
JOBS=${JOBS:-1}
THREADS=${THREADS:-1,2}
REPS=${REPS:-20}
REPS_LONG=${REPS_LONG:-5}
WARMUP=${WARMUP:-3}
SHIPPED=${SHIPPED:-data/model}
PYTHON=${PYTHON:-/usr/bin/python3}
NODE=${NODE:-node}
NPM=${NPM:-npm}
PAPER=$BUILD/paper_model
ONNX=$BUILD/onnx
ORT_DIR=$BUILD/ort
PL_ARGS=()
[ -n "${PIPELINES:-}" ] && PL_ARGS=(--pipelines "$PIPELINES")
CPU="$(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs"
LOAD_LOG=$BUILD/bench_load.txt  # the stamps again, for the merged output
stamp() { echo "== $1: $(date -u '+%H:%M:%S UTC'); load: $(cut -d' ' -f1-3 /proc/loadavg); $CPU" | tee -a "$LOAD_LOG"; }
py() { OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=tools "$PYTHON" -m "$@"; }

mkdir -p "$BUILD"
: > "$LOAD_LOG"
stamp "start $(date -u '+%Y-%m-%d')"
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --target bench_aits -j"$JOBS" >/dev/null
[ -f "$PAPER/model.json" ] || py bpc_ref.make_paper_model --out "$PAPER"

# ONNX export (cached: redone when the paper model is newer) and the ONNX Runtime runner.
ORT=0
if [ "${SKIP_ORT:-0}" != 1 ]; then
  if [ ! -f "$ONNX/manifest.json" ] || [ "$PAPER/model.json" -nt "$ONNX/manifest.json" ]; then
    py bpc_ref.export_onnx --model "$PAPER" --out "$ONNX" 2>&1 | grep -v -i "warning\|^ *$\|^  *[a-z_.]* = \|^  *if \|^  *raise" || true
    [ -f "$ONNX/manifest.json" ] || { echo "bench_aits.sh: ONNX export failed" >&2; exit 1; }
  fi
  if ! command -v "$NODE" >/dev/null || ! command -v "$NPM" >/dev/null; then
    echo "== ONNX Runtime skipped: node / npm not found (install Node.js >= 18, or set NODE / NPM; SKIP_ORT=1 silences this)"
  else
    # onnxruntime-node pinned in scripts/ort/package.json, installed outside git. --ignore-scripts: the package
    # ships the CPU binding and libonnxruntime; its install script only fetches optional GPU providers.
    if ! cmp -s scripts/ort/package.json "$ORT_DIR/package.json" || [ ! -d "$ORT_DIR/node_modules/onnxruntime-node" ]; then
      mkdir -p "$ORT_DIR"
      cp scripts/ort/package.json "$ORT_DIR/package.json"
      (cd "$ORT_DIR" && "$NPM" install --ignore-scripts --no-audit --no-fund --loglevel=error >/dev/null)
    fi
    if (cd "$ORT_DIR" && "$NODE" -e "require('onnxruntime-node')") 2>/dev/null; then
      ORT=1
    else
      echo "== ONNX Runtime skipped: onnxruntime-node does not load from $ORT_DIR (rm -rf it to reinstall)"
    fi
  fi
fi

CPP_OUT=$BUILD/bench_aits.out
IO_ARGS=()
[ -f "$ONNX/manifest.json" ] && IO_ARGS=(--io "$ONNX")
if [ "${SKIP_CPP:-0}" != 1 ]; then
  rm -f "$ONNX"/*.bpc.bin  # bpc's outputs of an earlier run: rewritten by this one
  "./$BUILD/bench_aits" --paper "$PAPER" --shipped "$SHIPPED" --threads "$THREADS" --reps "$REPS" \
    --reps-long "$REPS_LONG" --warmup "$WARMUP" "${IO_ARGS[@]}" "${PL_ARGS[@]}" | tee "$CPP_OUT"
fi
stamp "after C++"
TORCH_JSON=$BUILD/bench_torch.json
if [ "${SKIP_TORCH:-0}" != 1 ]; then
  PYTHONPATH=tools "$PYTHON" -m bpc_ref.bench_torch --paper "$PAPER" --shipped "$SHIPPED" --threads "$THREADS" \
    --reps "$REPS" --reps-long "$REPS_LONG" --warmup "$WARMUP" --json "$TORCH_JSON" "${PL_ARGS[@]}"
  stamp "after torch"
else
  echo '[]' > "$TORCH_JSON"
fi
ORT_JSON=$BUILD/bench_ort.json
rm -f "$ORT_JSON"
if [ "$ORT" = 1 ]; then
  BPC_ORT_DIR="$ORT_DIR" "$NODE" scripts/ort/bench_ort.mjs --dir "$ONNX" --threads "$THREADS" \
    --reps "$REPS" --warmup "$WARMUP" --json "$ORT_JSON"
  stamp "after ONNX Runtime"
fi
py bpc_ref.bench_peers --cpp "$CPP_OUT" --torch "$TORCH_JSON" --ort "$ORT_JSON" --onnx "$ONNX" --notes "$LOAD_LOG"
