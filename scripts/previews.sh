#!/usr/bin/env bash
# The README's previews, drawn by the bpc program itself with the shipped model (bpc generate --preview,
# bpc phase --plot; no Python, no Blender) -> data/model/figures/preview_wave_A15.png, phase_wave_A15.png.
# Usage: scripts/previews.sh [build dir]     (run by scripts/render_figures.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
bpc=${1:-build}/bpc
out=data/model/figures
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"
text="a person waves with the right hand"
# the edited motion's filmstrip: orange = the edited right arm, grey = the unedited motion (same text and seed)
"$bpc" generate --text "$text" --frames 120 --seed 7 --edit 'right_arm.A*=1.5' --out "$tmp/wave_A15.bvh" \
  --preview "$tmp/preview_wave_A15.png"
# the phase of both motions (blue: unedited, orange: edited)
"$bpc" generate --text "$text" --frames 120 --seed 7 --out "$tmp/wave.bvh"
"$bpc" phase "$tmp/wave.bvh" --plot "$tmp/phase_wave_A15.png" --compare "$tmp/wave_A15.bvh" > /dev/null
# (written outside the model directory first: bpc never writes over a file of the model it uses)
cp "$tmp/preview_wave_A15.png" "$tmp/phase_wave_A15.png" "$out/"
