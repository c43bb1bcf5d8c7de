#!/usr/bin/env bash
# Rebuild the dataset cache and retrain every stage of the shipped model, then export it to data/model.
# Usage: scripts/train_all.sh /path/to/unpacked/bandai-namco-data   (e.g. a folder holding
#        Bandai-Namco-Research-Motiondataset-{1,2}; unpack ../shared/data/bandai-namco-motion.tar.xz there)
# Stages are resumable: if this script is interrupted, run it again. Two stages run side by side where
# the dependency graph allows (vae || pae || text, denoiser || flow, lcm || control-flow), one thread each.
# BPC_SEED=1: take the text encoder and the phase extractor from the committed data/model instead of
# retraining them, where their configs equal the training config's (python -m bpc_ref.seed_run).
# BPC_RUN: run folder (default runs/shipped; keep it outside the repo to survive a clean checkout).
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
if [ "${BPC_SEED:-0}" = 1 ]; then $py -m bpc_ref.seed_run --run "$run" --stages text pae || true; fi
par vae pae text
stage augment
par denoiser flow
par lcm control-flow
stage control-lcm
$py -m bpc_ref.evaluate_vae --run "$run" | tee "$run/vae_eval.txt"
$py -m bpc_ref.export --run "$run" --out data/model
