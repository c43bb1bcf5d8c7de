#!/usr/bin/env bash
# Does the shipped model do what the README's texts say? Generates "waves with the right hand" and "walks
# forward" with the C++ CLI (LCM and flow, seeds 1-3, 120 frames) and compares them with the real held-out
# test clips of the same label (python -m bpc_ref.check_motion). Writes data/model/figures/check_motion.md.
# Usage: scripts/check_motion.sh [build dir]   (needs the dataset cache in cache/motion)
set -euo pipefail
cd "$(dirname "$0")/.."
bpc=${1:-build}/bpc
export PYTHONPATH=tools OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
tmp=$(mktemp -d)
out=data/model/figures/check_motion.md
{
  echo "# Motion check of the shipped model (scripts/check_motion.sh)"
  echo
  echo "Generated with \`bpc generate --frames 120 --seed S --sampler K\`, compared with the real held-out test"
  echo "clips of the same content label (\`python -m bpc_ref.check_motion\`, whose docstring defines the columns:"
  echo "osc = temporal std of the root-relative position, cm; fast = the same above ~0.75 Hz, cm; hz = dominant"
  echo "frequency; lift = std of the foot height, cm; straightness = net displacement / path length)."
  for spec in "wave-right-hand|a person waves with the right hand" "walk|a person walks forward"; do
    content=${spec%%|*} text=${spec#*|}
    files=()
    for sampler in lcm flow; do
      for seed in 1 2 3; do
        f="$tmp/$content-$sampler-seed$seed.json"
        "$bpc" generate --text "$text" --frames 120 --seed $seed --sampler $sampler --json "$f" >/dev/null
        files+=("$f")
      done
    done
    echo
    echo "## \"$text\""
    echo
    /usr/bin/python3 -m bpc_ref.check_motion --content "$content" "${files[@]}" | sed "s|$tmp/||g"
  done
} > "$out"
rm -rf "$tmp"
cat "$out"
