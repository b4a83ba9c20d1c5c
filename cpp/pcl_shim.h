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

/// Statistical outlier removal: drops points whose mean distance to their `k` nearest
/// neighbours is more than `std_mul` standard deviations above the cloud's mean.
rust::Vec<float> statistical_outlier_removal(rust::Slice<const float> xyz, int32_t k, float std_mul);

/// Integral-image normals on an organised cloud (`width` x `height`, NaN = no point), flipped
/// toward `viewpoint`. Returns nx, ny, nz, curvature per pixel (NaN where undefined).
rust::Vec<float> integral_image_normals(rust::Slice<const float> xyz, int32_t width, int32_t height,
                                        std::array<float, 3> viewpoint, float max_depth_change,
                                        float smoothing);

}  // namespace pushgrasp
