#!/usr/bin/env bash
# AITS benchmark of bpc (docs/performance.md): builds bench_aits, writes the random-weight paper-size model,
# runs the C++ pipelines at 1 and 2 threads, then the PyTorch reference on the same weights, and prints the
# merged table (ratio = torch / C++, > 1 means C++ is faster).
#   scripts/bench_aits.sh                      # full run (paper + data/model when present)
#   REPS=5 REPS_LONG=2 scripts/bench_aits.sh   # quicker
# Env: BUILD (build-bench), JOBS (1), THREADS (1,2), REPS (20), REPS_LONG (5), WARMUP (3), SHIPPED (data/model),
#      PYTHON (/usr/bin/python3), SKIP_TORCH=1 (C++ only).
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
PAPER=$BUILD/paper_model

echo "== $(date -u '+%Y-%m-%d %H:%M:%S UTC'); load: $(cut -d' ' -f1-3 /proc/loadavg); $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs"
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --target bench_aits -j"$JOBS" >/dev/null
if [ ! -f "$PAPER/model.json" ]; then
  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=tools "$PYTHON" -m bpc_ref.make_paper_model --out "$PAPER"
fi
CPP_OUT=$BUILD/bench_aits.out
"./$BUILD/bench_aits" --paper "$PAPER" --shipped "$SHIPPED" --threads "$THREADS" --reps "$REPS" \
  --reps-long "$REPS_LONG" --warmup "$WARMUP" | tee "$CPP_OUT"
echo "== load after C++: $(cut -d' ' -f1-3 /proc/loadavg)"
if [ "${SKIP_TORCH:-0}" != 1 ]; then
  PYTHONPATH=tools "$PYTHON" -m bpc_ref.bench_torch --paper "$PAPER" --shipped "$SHIPPED" --threads "$THREADS" \
    --reps "$REPS" --reps-long "$REPS_LONG" --warmup "$WARMUP" --cpp "$CPP_OUT" --json "$BUILD/bench_torch.json"
  echo "== load after torch: $(cut -d' ' -f1-3 /proc/loadavg)"
fi
