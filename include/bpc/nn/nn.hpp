// bpc/nn/nn.hpp - every kernel of bpc::nn (see docs/kernels.md).
#pragma once

#include "bpc/nn/activations.hpp"
#include "bpc/nn/attention.hpp"
#include "bpc/nn/conv1d.hpp"
#include "bpc/nn/embedding.hpp"
#include "bpc/nn/gemm.hpp"
#include "bpc/nn/layer_norm.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/transformer.hpp"
