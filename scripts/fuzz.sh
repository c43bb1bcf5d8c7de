#!/usr/bin/env bash
# scripts/fuzz.sh [SECONDS] [TARGET...] - builds the libFuzzer targets of tests/fuzz (clang, ASan + UBSan, the
# library instrumented too) in build-fuzz/ and runs each for SECONDS (default 60): npz bvh edit model_json.
#
# Seed corpora come from the repo's own small files (data/golden, data/test_model), made fresh in
# build-fuzz/seeds/; what a run finds is kept in build-fuzz/corpus/TARGET, crashes in build-fuzz/crashes/.
# Each input must finish in 1 s (-timeout=1; FUZZ_TIMEOUT=N on a machine too loaded to give the fuzzer a core)
# within 1 GB (-rss_limit_mb=1024). Prints one line per target:
# executions, seconds, and whether it found anything; exit status 1 when any target failed.
# Environment: JOBS (build parallelism, default 2), NICE (default 19: fuzzing must not slow other work).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
shift || true
targets=${*:-npz bvh edit model_json}
b=build-fuzz
run() { nice -n "${NICE:-19}" "$@"; }

run cmake -S . -B "$b" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DBPC_FUZZ=ON -DBPC_BUILD_TESTS=OFF -DBPC_BUILD_BENCHMARKS=OFF >/dev/null
run cmake --build "$b" -j"${JOBS:-2}" --target $(for t in $targets; do printf 'fuzz_%s ' "$t"; done)

# ---- seeds ----
s=$b/seeds
rm -rf "$s"
mkdir -p "$s"/{npz,bvh,edit,model_json} "$b"/crashes
cp data/golden/npz_stored.npz data/golden/npz_deflate.npz data/golden/npy_v1.npy data/golden/npy_v2.npy \
   data/golden/npy_v3.npy data/test_model/motion_stats.npz "$s/npz/"
cp data/golden/pipeline_synthetic.bvh "$s/bvh/full.bvh"
# the same hierarchy with 3 frames (short inputs run faster), and at 10 fps
awk '/^Frames:/ {print "Frames: 3"; next} {print} /^Frame Time:/ {n = 3; while (n-- > 0 && (getline l) > 0) print l; exit}' \
  data/golden/pipeline_synthetic.bvh > "$s/bvh/short.bvh"
sed 's/^Frame Time:.*/Frame Time: 0.1/' "$s/bvh/short.bvh" > "$s/bvh/slow.bvh"
python3 - "$s/edit" <<'PY'
import json, sys
meta = json.load(open("data/golden/pipeline_phase.json"))
texts = [c["text"] for c in meta["parse_ok"] + meta["parse_bad"]]
texts += [e for c in meta["edit_cases"] for e in c["edits"]]
for i, t in enumerate(dict.fromkeys(texts)):
    open(f"{sys.argv[1]}/{i:03d}", "w").write(t)
PY
cp data/test_model/model.json "$s/model_json/"

# ---- runs ----
status=0
for t in $targets; do
  mkdir -p "$b/corpus/$t"
  log=$b/fuzz_$t.log
  set +e
  run "$b/tests/fuzz/fuzz_$t" "$b/corpus/$t" "$s/$t" -max_total_time="$secs" -timeout="${FUZZ_TIMEOUT:-1}" -rss_limit_mb=1024 \
    -artifact_prefix="$b/crashes/${t}-" -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  took=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  if [ "$rc" -eq 0 ]; then verdict="ok"; else verdict="FAILED (exit $rc, see $log and $b/crashes)"; status=1; fi
  echo "fuzz_$t: ${execs:-?} executions in ${secs} s (${took:-?}/s), $(ls "$b/corpus/$t" | wc -l) corpus inputs: $verdict"
done
exit $status
