#!/usr/bin/env bash
# Rebuild the dataset cache and retrain every stage of the shipped model, then export it to data/model.
# Usage: scripts/train_all.sh /path/to/unpacked/bandai-namco-data   (e.g. a folder holding
#        Bandai-Namco-Research-Motiondataset-{1,2}; unpack ../shared/data/bandai-namco-motion.tar.xz there)
# Stages are resumable: if this script is interrupted, run it again. Two stages run side by side where
# the dependency graph allows (vae || pae || text, denoiser || flow, lcm || control-flow), one thread each.
set -euo pipefail
src=${1:?usage: scripts/train_all.sh DATA_DIR}
cd "$(dirname "$0")/.."
export PYTHONPATH=tools OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
py=/usr/bin/python3
run=${BPC_RUN:-runs/shipped}
mkdir -p "$run"
stage() { $py -m bpc_ref.train "$1" --run "$run" --threads 1 >> "$run/$1.out" 2>&1; }
# Run stages side by side; fail if any of them fails.
par() { local pids=() p; for s in "$@"; do stage "$s" & pids+=($!); done; for p in "${pids[@]}"; do wait "$p"; done; }
[ -f cache/motion/meta.json ] || $py -m bpc_ref.dataset build --src "$src" --out cache/motion
par vae pae text
par denoiser flow
par lcm control-flow
stage control-lcm
$py -m bpc_ref.evaluate_vae --run "$run" | tee "$run/vae_eval.txt"
$py -m bpc_ref.export --run "$run" --out data/model
