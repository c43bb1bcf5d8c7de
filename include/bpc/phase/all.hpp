// bpc/phase/phase.hpp - everything of the phase module: body parts, parameters, manifold, edits.
#pragma once

#include "bpc/phase/edits.hpp"
#include "bpc/phase/params.hpp"
#include "bpc/phase/parts.hpp"
