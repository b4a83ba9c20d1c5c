// Task-level shim over OpenCV 4.6, mirrored by src/ffi/opencv.rs. Images cross as
// row-major slices; cv::Mat wraps them without copying.
#pragma once
#include <cstdint>

#include "rust/cxx.h"

namespace pushgrasp {

/// Counts pixels where lo < |a - b| < hi (two f32 images of rows x cols).
uint64_t count_changed(rust::Slice<const float> a, rust::Slice<const float> b, int32_t rows,
                       int32_t cols, float lo, float hi);

/// The mask of those pixels: 255 where changed, 0 elsewhere.
rust::Vec<uint8_t> change_mask(rust::Slice<const float> a, rust::Slice<const float> b,
                               int32_t rows, int32_t cols, float lo, float hi);

}  // namespace pushgrasp
