// Task-level shim over PCL 1.13, mirrored by src/ffi/pcl.rs. PCL types stay here;
// clouds cross as flat xyz slices (f32, metres).
#pragma once
#include <array>
#include <cstdint>
#include <memory>

#include "rust/cxx.h"

namespace pushgrasp {

/// Voxel-grid downsampling: one centroid per occupied `leaf` cube (metres).
rust::Vec<float> voxel_filter(rust::Slice<const float> xyz, float leaf);

/// A cloud and its kd-tree, built once, whose radius normals any number of threads compute
/// in disjoint ranges at once (the tree's searches are const): the caller's thread pool does
/// the work, so no OpenMP team is left spinning beside it.
struct NormalEstimator {
  struct Impl;  // the PCL cloud and tree, in pcl_shim.cc
  std::unique_ptr<Impl> impl;
  NormalEstimator();
  ~NormalEstimator();
};

/// The estimator of `xyz` (finite points) for neighbours within `radius`, normals flipped
/// toward `viewpoint`.
std::unique_ptr<NormalEstimator> normal_estimator(rust::Slice<const float> xyz, float radius,
                                                  std::array<float, 3> viewpoint);

/// Points `start..end` as PCL's NormalEstimation computes them: nx, ny, nz, curvature per
/// point; a point with fewer than three neighbours gets NaN.
rust::Vec<float> estimate_normals_range(const NormalEstimator& e, size_t start, size_t end);

/// Statistical outlier removal: drops points whose mean distance to their `k` nearest
/// neighbours is more than `std_mul` standard deviations above the cloud's mean.
rust::Vec<float> statistical_outlier_removal(rust::Slice<const float> xyz, int32_t k, float std_mul);

/// Integral-image normals on an organised cloud (`width` x `height`, NaN = no point), flipped
/// toward `viewpoint`. Returns nx, ny, nz, curvature per pixel (NaN where undefined).
rust::Vec<float> integral_image_normals(rust::Slice<const float> xyz, int32_t width, int32_t height,
                                        std::array<float, 3> viewpoint, float max_depth_change,
                                        float smoothing);

}  // namespace pushgrasp
