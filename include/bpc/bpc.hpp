// bpc/bpc.hpp - umbrella header of the C++ API: the pipeline (Model, Context, GenerateParams, Motion), phase
// parameters / manifold / edits and the sampler types. The kernels and model components stay in
// bpc/nn/*.hpp and bpc/model/*.hpp (include them directly to build your own pipeline); the C API is bpc/bpc.h.
#pragma once

#include "bpc/phase/all.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/sampler/all.hpp"
