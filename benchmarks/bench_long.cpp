// bench_long - the time of a long motion against its length (issue 14, docs/long_motion.md): AITS-style (from
// a text embedding to the normalised features: every window's sampler + decode + cross-fade), then the
// kinematics (features -> joints and rotations, foot lock) of the whole motion, best of --reps runs.
//
//   ./build/bench_long --model data/model --frames 196,500,1000,2000,4000 --sampler lcm --steps 1 --reps 5
//
// One line per length: "LONG <sampler> frames=<n> windows=<w> aits_ms=<ms> kinematics_ms=<ms> ms_per_frame=<ms>".
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "bpc/pipeline.hpp"

int main(int argc, char** argv) {
  std::string model_dir = "data/model", sampler = "lcm", text = "a person walks forward", frames_list = "196,500,1000,2000,4000";
  int steps = 0, reps = 5;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--model") model_dir = v;
    else if (k == "--frames") frames_list = v;
    else if (k == "--sampler") sampler = v;
    else if (k == "--steps") steps = std::atoi(v.c_str());
    else if (k == "--reps") reps = std::max(1, std::atoi(v.c_str()));
    else if (k == "--text") text = v;
    else {
      std::fprintf(stderr, "bench_long: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  try {
    const bpc::Model model = bpc::Model::load(model_dir);
    bpc::Context ctx(model);
    bpc::GenerateParams p;
    p.embedding = ctx.embed(text);
    p.sampler = bpc::sampler_kind_from_string(sampler);
    p.steps = steps;
    std::stringstream ss(frames_list);
    for (std::string f; std::getline(ss, f, ',');) {
      p.n_frames = std::atoi(f.c_str());
      double best = 1e300, best_kin = 1e300;
      for (int r = 0; r <= reps; ++r) {  // run 0 warms up
        const auto t0 = std::chrono::steady_clock::now();
        ctx.generate_features(p);
        const auto t1 = std::chrono::steady_clock::now();
        bpc::Motion m = ctx.last();
        model.kinematics(m);
        const auto t2 = std::chrono::steady_clock::now();
        if (r == 0) continue;
        best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
        best_kin = std::min(best_kin, std::chrono::duration<double, std::milli>(t2 - t1).count());
      }
      const size_t windows = std::max<size_t>(1, ctx.last().windows.size());
      std::printf("LONG %s frames=%d windows=%zu aits_ms=%.2f kinematics_ms=%.2f ms_per_frame=%.4f\n", sampler.c_str(),
                  p.n_frames, windows, best, best_kin, (best + best_kin) / p.n_frames);
    }
  } catch (const bpc::Error& e) {
    std::fprintf(stderr, "bench_long: %s\n", e.what());
    return 1;
  }
  return 0;
}
