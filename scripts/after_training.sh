#!/usr/bin/env bash
# After scripts/train_all.sh has exported a new model to data/model: refresh everything that describes it.
#   1. training logs + stage table for the model card (bpc_ref.model_card),
#   2. the shipped-model golden file (data/golden/shipped.npz, checked by tests/test_shipped.cpp),
#   3. the C++ build and the whole test suite,
#   4. the stick-figure strips (scripts/render_figures.sh) and the motion check of the two README texts
#      (scripts/check_motion.sh: generated vs real test clips -> data/model/figures/check_motion.md).
# The results tables (docs/results.md) are separate: scripts/reproduce_results.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH=tools OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
py=/usr/bin/python3
run=${BPC_RUN:-runs/shipped}
$py -m bpc_ref.model_card --run "$run" --out data/model > "$run/stage_table.md"
$py -m bpc_ref.golden_shipped
cmake -S . -B build >/dev/null && cmake --build build -j2 >/dev/null
ctest --test-dir build --output-on-failure -j2 | tail -n 3
scripts/render_figures.sh build >/dev/null
scripts/check_motion.sh build
