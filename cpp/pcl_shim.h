// Task-level shim over PCL 1.13, mirrored by src/ffi/pcl.rs. PCL types stay here;
// clouds cross as flat xyz slices (f32, metres).
#pragma once
#include <array>
#include <cstdint>

#include "rust/cxx.h"

namespace pushgrasp {

/// Voxel-grid downsampling: one centroid per occupied `leaf` cube (metres).
rust::Vec<float> voxel_filter(rust::Slice<const float> xyz, float leaf);

/// Radius normals (NormalEstimationOMP), flipped toward `viewpoint`. Returns nx, ny, nz,
/// curvature per point; points without enough neighbours get NaN normals.
rust::Vec<float> estimate_normals(rust::Slice<const float> xyz, float radius,
                                  std::array<float, 3> viewpoint, int32_t threads);

}  // namespace pushgrasp
