// examples/consumer_cpp/main.cpp - a C++17 consumer of an installed bpc: the C API behind RAII handles, and
// the header-only skeleton module (bpc/skeleton/skeleton.hpp) read from the same model directory.
//
//   consumer_cpp [MODEL_DIR] [OUT.gltf]       exit status 0 on success
#include <bpc/bpc.h>
#include <bpc/skeleton/skeleton.hpp>

#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

struct ModelDeleter {
  void operator()(bpc_model* m) const { bpc_model_free(m); }
};
struct ContextDeleter {
  void operator()(bpc_context* c) const { bpc_context_free(c); }
};
using ModelPtr = std::unique_ptr<bpc_model, ModelDeleter>;
using ContextPtr = std::unique_ptr<bpc_context, ContextDeleter>;

void check(bpc_status s, const char* what) {
  if (s != BPC_OK) throw std::runtime_error(std::string(what) + ": " + bpc_status_name(s) + ": " + bpc_last_error());
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string dir;
    if (argc > 1) {
      dir = argv[1];
    } else {
      std::vector<char> buf(4096);
      check(bpc_default_model_dir(buf.data(), buf.size()), "bpc_default_model_dir");
      dir = buf.data();
    }
    const std::string out = argc > 2 ? argv[2] : "consumer_cpp.gltf";
    bpc_model* raw = nullptr;
    check(bpc_model_load(dir.c_str(), &raw), "bpc_model_load");
    ModelPtr model(raw);
    bpc_model_info info;
    check(bpc_model_get_info(model.get(), &info), "bpc_model_get_info");

    // The header-only skeleton module agrees with the C API's skeleton query.
    const bpc::skel::Skeleton skel = bpc::skel::Skeleton::load(dir + "/skeleton.json");
    std::vector<int> parents(static_cast<size_t>(info.n_joints));
    check(bpc_model_get_skeleton(model.get(), parents.data(), parents.size(), nullptr, 0), "bpc_model_get_skeleton");
    if (skel.n_joints() != info.n_joints || skel.parents != parents)
      throw std::runtime_error("skeleton.json and bpc_model_get_skeleton disagree");
    for (int j = 0; j < info.n_joints; ++j)
      if (skel.names[static_cast<size_t>(j)] != bpc_model_joint_name(model.get(), j))
        throw std::runtime_error("joint names disagree");

    bpc_context* craw = nullptr;
    check(bpc_context_create(model.get(), &craw), "bpc_context_create");
    ContextPtr ctx(craw);
    bpc_generate_params p = bpc_generate_default_params();
    p.text = "a person walks forward";
    p.n_frames = info.max_frames < 24 ? info.max_frames : 24;
    check(bpc_generate(ctx.get(), &p), "bpc_generate");
    std::vector<float> rot(bpc_output_size(ctx.get(), BPC_OUTPUT_ROTATIONS));
    check(bpc_get_output(ctx.get(), BPC_OUTPUT_ROTATIONS, rot.data(), rot.size()), "bpc_get_output");
    check(bpc_write_gltf(ctx.get(), out.c_str()), "bpc_write_gltf");
    std::printf("bpc %s: %d joints (%s ... %s), %d frames, %zu rotation floats -> %s\n", bpc_version(), info.n_joints,
                skel.names.front().c_str(), skel.names.back().c_str(), bpc_motion_frames(ctx.get()), rot.size(),
                out.c_str());
    return rot.size() == static_cast<size_t>(p.n_frames) * static_cast<size_t>(info.n_joints) * 4 ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "consumer_cpp: %s\n", e.what());
    return 1;
  }
}
