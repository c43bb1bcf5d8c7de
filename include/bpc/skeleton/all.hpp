// bpc/skeleton/all.hpp - the skeleton module: skeleton.json, rotations, features <-> motion, BVH, JSON and
// glTF output.
#pragma once

#include "bpc/skeleton/bvh.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/foot_lock.hpp"
#include "bpc/skeleton/gltf.hpp"
#include "bpc/skeleton/json_output.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"
