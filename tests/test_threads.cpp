// Several threads generating on one shared Model, each with its own Context (the threading promise of
// bpc/pipeline.hpp). Built into its own binary (bpc_thread_tests) so that the tsan preset builds and runs just
// this: cmake --preset tsan && cmake --build --preset tsan && ctest --preset tsan. OpenMP is limited to one
// thread per worker (libgomp is not TSan-instrumented; the promise under test is about the bpc threads).
#include <gtest/gtest.h>

#include <thread>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/pipeline.hpp"
#include "golden.hpp"

using namespace bpc;

namespace {

struct Result {
  Mat features, positions, amplitude, edited;
};

// One worker's jobs: every sampler, a controlled generation, phase extraction and edits, an embedding.
std::vector<Result> run_jobs(const Model& model, int worker) {
#ifdef _OPENMP
  omp_set_num_threads(1);
#endif
  Context ctx(model);
  std::vector<Result> out;
  const SamplerKind kinds[3] = {SamplerKind::LCM, SamplerKind::DDIM, SamplerKind::Flow};
  for (int j = 0; j < 4; ++j) {
    GenerateParams p;
    p.text = j % 2 ? "a person walks forward" : "a person waves with the right hand";
    p.n_frames = 8 + 4 * j;
    p.seed = static_cast<std::uint64_t>(j);
    p.sampler = kinds[j % 3];
    p.steps = p.sampler == SamplerKind::LCM ? 1 : 2;
    Result r;
    const phase::PhaseParams ph = ctx.extract_phase(ctx.generate(p).features_norm);
    r.amplitude = ph.A;
    if (p.sampler != SamplerKind::DDIM) {  // the test model has ControlNets for LCM and flow
      p.control = model.apply_edits(ph, std::vector<std::string>{"right_arm.A*=1.5", "legs.F*=0.5"});
      r.edited = p.control;
    }
    const Motion& m = ctx.generate(p);
    r.features = m.features;
    r.positions = m.positions;
    out.push_back(r);
  }
  (void)worker;
  return out;
}

}  // namespace

TEST(Threads, SeveralThreadsShareOneModelWithTheirOwnContexts) {
  const Model model = Model::load(test::data_path("test_model"));
  const std::vector<Result> serial = run_jobs(model, -1);
  constexpr int kThreads = 4;
  std::vector<std::vector<Result>> got(kThreads);
  {
    const Model shared = model;  // copies share the components
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) threads.emplace_back([&, t] { got[t] = run_jobs(shared, t); });
    for (auto& th : threads) th.join();
  }
  for (int t = 0; t < kThreads; ++t) {
    ASSERT_EQ(got[t].size(), serial.size());
    for (size_t j = 0; j < serial.size(); ++j) {
      EXPECT_EQ(got[t][j].features, serial[j].features) << "thread " << t << " job " << j;
      EXPECT_EQ(got[t][j].positions, serial[j].positions) << "thread " << t << " job " << j;
      EXPECT_EQ(got[t][j].amplitude, serial[j].amplitude) << "thread " << t << " job " << j;
      EXPECT_EQ(got[t][j].edited, serial[j].edited) << "thread " << t << " job " << j;
    }
  }
}
