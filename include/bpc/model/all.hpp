// bpc/model/all.hpp - every model component of bpc (docs/models.md).
#pragma once

#include "bpc/model/controlnet.hpp"
#include "bpc/model/denoiser.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/model/phase_encoder.hpp"
#include "bpc/model/phase_extractor.hpp"
#include "bpc/model/text_encoder.hpp"
#include "bpc/model/vae.hpp"
