#!/bin/bash
# The seam table of docs/long_motion.md ("The seam"): a 2,000-frame walk per seed and sampler, with and without
# latent inpainting, each BVH measured by tools/bpc_ref/seams.py (its own BVH reader and forward kinematics);
# one markdown row per sampler and mode, means over the seeds.
#
#   scripts/seam_table.sh [--bpc build/bpc] [--model data/model] [--seeds 8] [--work DIR]
#                         [--samplers "lcm ddim flow"]   # a subset (a model without some backbones)
#
# Needs the Python reference stack (/usr/bin/python3 with numpy). About 1.5 min
# for 8 seeds on the 2-core development machine.
set -euo pipefail
cd "$(dirname "$0")/.."
BPC=build/bpc MODEL=data/model SEEDS=8 WORK= SAMPLERS="lcm ddim flow"
while [ $# -gt 0 ]; do
  case "$1" in
    --bpc) BPC=$2; shift 2 ;;
    --model) MODEL=$2; shift 2 ;;
    --seeds) SEEDS=$2; shift 2 ;;
    --work) WORK=$2; shift 2 ;;
    --samplers) SAMPLERS=$2; shift 2 ;;
    *) echo "seam_table.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
for s in $SAMPLERS; do
  case $s in lcm|ddim|flow) ;; *) echo "seam_table.sh: unknown sampler '$s' (lcm, ddim, flow)" >&2; exit 2 ;; esac
done
PY=${PYTHON:-/usr/bin/python3}
[ -x "$BPC" ] || { echo "seam_table.sh: no bpc program at '$BPC' (build it first)" >&2; exit 1; }
[ -n "$WORK" ] || WORK=$(mktemp -d)
mkdir -p "$WORK"
echo "| sampler | windows conditioned | seam max d (mean / max) | own spans max d (median / p95) | seam / own (lowest - highest seed) | percentile | seam mismatch | feet in blends / elsewhere | foot speed change, seams max / elsewhere max (m/frame) | hips height per 192-frame block (m) |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for cfg in "lcm 1" "lcm 4" "ddim 50" "flow 20"; do
  set -- $cfg
  case " $SAMPLERS " in *" $1 "*) ;; *) continue ;; esac
  for mode in inpainting no; do
    flag=; [ $mode = no ] && flag=--no-inpaint
    for s in $(seq 1 "$SEEDS"); do
      "$BPC" generate --model "$MODEL" --text "a person walks forward" --frames 2000 --seed "$s" --sampler "$1" \
        --steps "$2" $flag --out "$WORK/w.bvh" > "$WORK/gen_$s.txt" 2>&1
      PYTHONPATH=tools "$PY" -m bpc_ref.seams "$WORK/w.bvh" --window 196 --overlap 32 \
        --json "$WORK/s_$s.json" > /dev/null
    done
    "$PY" - "$1 $2" "$mode" "$WORK" "$SEEDS" <<'PY'
import json, re, sys
import numpy as np
label, mode, work, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
rs = [json.load(open("%s/s_%d.json" % (work, s))) for s in range(1, n + 1)]
mm = [float(re.search(r"seam mismatch ([0-9.]+)", open("%s/gen_%d.txt" % (work, s)).read()).group(1))
      for s in range(1, n + 1)]
f = lambda a, b: np.array([r[a][b] for r in rs])
ratio = f("seams", "ratio_mean_to_own_median")
print("| %s | %s | %.3f / %.3f | %.3f / %.3f | %.2f (%.2f - %.2f) | %.0f | %.2f - %.2f | %.2f | %.2f / %.2f | %.3f - %.3f |"
      % (label, mode, f("seams", "mean_max_d").mean(), f("seams", "max_max_d").max(),
         f("own", "median_max_d").mean(), f("own", "p95_max_d").mean(), ratio.mean(), ratio.min(), ratio.max(),
         f("seams", "median_percentile").mean(), min(mm), max(mm), f("blend_amplitude", "ratio").mean(),
         f("feet", "seam_max_speed_change").max(), f("feet", "own_max_speed_change").max(),
         f("root_height", "min_block").min(), f("root_height", "max_block").max()))
PY
  done
done
