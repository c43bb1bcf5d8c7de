// bench_ort.mjs - ONNX Runtime (CPU, onnxruntime-node) peer of bench_aits: times the graphs that
// tools/bpc_ref/export_onnx.py wrote and compares their outputs with PyTorch's and bpc's (docs/onnx.md).
//
//   node scripts/ort/bench_ort.mjs --dir build-bench/onnx --threads 1,2 --reps 20 --warmup 3 [--json ort.json]
//
// onnxruntime-node is resolved from $BPC_ORT_DIR/node_modules (scripts/bench_aits.sh installs it into
// build-bench/ort with `npm install --ignore-scripts`: the native binding and libonnxruntime ship in the package,
// the install script only fetches optional GPU providers) or, unset, by the usual node_modules lookup.
//
// One session per graph and thread count: graphOptimizationLevel 'all', executionMode 'sequential',
// intraOpNumThreads = n, interOpNumThreads 1. Warm-up runs, then --reps timed runs of session.run on the saved
// input (input tensors made once, outside the timed region). Prints per graph / threads mean, p50, p90 ms as
//   ORT <graph> threads=<n> <mean> ms p50=<ms> p90=<ms> reps=<n>
// and per output the largest absolute difference against PyTorch's output (<graph>.<name>.bin) and against
// bpc's (<graph>.<name>.bpc.bin, written by `bench_aits --io DIR`; n/a when missing):
//   ORTDIFF <graph> <output> ort-torch=<d> ort-bpc=<d> max|torch|=<x>
// (bpc vs PyTorch needs no ORT: tools/bpc_ref/bench_peers.py computes it from the same files).
import { readFileSync, existsSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { join, resolve } from 'node:path';
import { performance } from 'node:perf_hooks';

function parseArgs(argv) {
  const a = { dir: 'build-bench/onnx', threads: [1, 2], reps: 20, warmup: 3, graphs: null, json: null };
  for (let i = 2; i < argv.length; ++i) {
    const k = argv[i], v = argv[i + 1];
    if (k === '--dir') a.dir = v;
    else if (k === '--threads') a.threads = v.split(',').filter(Boolean).map(Number);
    else if (k === '--reps') a.reps = Number(v);
    else if (k === '--warmup') a.warmup = Number(v);
    else if (k === '--graphs') a.graphs = v.split(',').filter(Boolean);
    else if (k === '--json') a.json = v;
    else {
      console.error(`bench_ort: unknown argument ${k}\nusage: bench_ort.mjs --dir DIR [--threads 1,2] [--reps N] ` +
                    '[--warmup N] [--graphs a,b] [--json FILE]');
      process.exit(2);
    }
    ++i;
  }
  return a;
}

function loadOrt() {
  const base = process.env.BPC_ORT_DIR ? resolve(process.env.BPC_ORT_DIR, 'package.json') : import.meta.url;
  return createRequire(base)('onnxruntime-node');
}

// Raw little-endian float32 file -> Float32Array (copied: aligned, owned).
function readF32(path) {
  const b = readFileSync(path);
  const out = new Float32Array(b.length / 4);
  new Uint8Array(out.buffer).set(b);
  return out;
}

function maxAbsDiff(a, b) {
  if (!a || !b) return null;
  if (a.length !== b.length) return NaN;
  let d = 0;
  for (let i = 0; i < a.length; ++i) d = Math.max(d, Math.abs(a[i] - b[i]));
  return d;
}
const fmt = (x) => (x === null ? 'n/a' : x.toPrecision(3));

function pct(sorted, q) {
  const pos = q * (sorted.length - 1), i = Math.floor(pos), f = pos - i;
  return i + 1 < sorted.length ? sorted[i] * (1 - f) + sorted[i + 1] * f : sorted[i];
}

async function main() {
  const args = parseArgs(process.argv);
  const ort = loadOrt();
  const manifest = JSON.parse(readFileSync(join(args.dir, 'manifest.json'), 'utf8'));
  const names = args.graphs ?? Object.keys(manifest.graphs);
  const rows = [], diffs = [];
  console.log(`onnxruntime-node ${ort.env?.versions?.common ?? '?'} on ${args.dir} (model ${manifest.model_name}, ` +
              `${manifest.frames} frames)`);
  for (const g of names) {
    const entry = manifest.graphs[g];
    if (!entry) {
      console.log(`  ${g}: not in ${args.dir}/manifest.json: skipped`);
      continue;
    }
    const feeds = {};
    for (const inp of entry.inputs) feeds[inp.name] = new ort.Tensor('float32', readF32(join(args.dir, inp.file)), inp.shape);
    for (const n of args.threads) {
      const session = await ort.InferenceSession.create(join(args.dir, entry.onnx), {
        graphOptimizationLevel: 'all', executionMode: 'sequential', intraOpNumThreads: n, interOpNumThreads: 1,
      });
      let out = null;
      for (let i = 0; i < args.warmup; ++i) out = await session.run(feeds);
      const ts = [];
      for (let i = 0; i < args.reps; ++i) {
        const t0 = performance.now();
        out = await session.run(feeds);
        ts.push(performance.now() - t0);
      }
      const mean = ts.reduce((s, x) => s + x, 0) / ts.length;
      const sorted = [...ts].sort((x, y) => x - y);
      const row = { graph: g, threads: n, mean, p50: pct(sorted, 0.5), p90: pct(sorted, 0.9), reps: ts.length };
      rows.push(row);
      console.log(`ORT ${g} threads=${n} ${mean.toFixed(2)} ms p50=${row.p50.toFixed(2)} p90=${row.p90.toFixed(2)} ` +
                  `reps=${row.reps}`);
      if (n === args.threads[0]) {  // outputs do not depend on the thread count beyond rounding: compare once
        for (const o of entry.outputs) {
          const torchOut = readF32(join(args.dir, o.file));
          const bpcPath = join(args.dir, o.file.replace(/\.bin$/, '.bpc.bin'));
          const bpcOut = existsSync(bpcPath) ? readF32(bpcPath) : null;
          const got = out[o.name].data;
          const d = { graph: g, output: o.name, ort_torch: maxAbsDiff(got, torchOut), ort_bpc: maxAbsDiff(got, bpcOut),
                      max_torch: maxAbsDiff(torchOut, new Float32Array(torchOut.length)) };
          diffs.push(d);
          console.log(`ORTDIFF ${g} ${o.name} ort-torch=${fmt(d.ort_torch)} ort-bpc=${fmt(d.ort_bpc)} ` +
                      `max|torch|=${fmt(d.max_torch)}`);
        }
      }
      await session.release?.();
    }
  }
  if (args.json) writeFileSync(args.json, JSON.stringify({ rows, diffs }, null, 1));
}

main().catch((e) => {
  console.error(`bench_ort: ${e.stack ?? e}`);
  process.exit(1);
});
