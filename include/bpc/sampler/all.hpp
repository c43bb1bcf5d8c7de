// bpc/sampler/all.hpp - the sampler module: portable RNG, DDPM schedule, DDIM / LCM / flow samplers.
#pragma once

#include "bpc/sampler/rng.hpp"
#include "bpc/sampler/samplers.hpp"
#include "bpc/sampler/schedule.hpp"
