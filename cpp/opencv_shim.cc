#include "pushgrasp/cpp/opencv_shim.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <stdexcept>

namespace pushgrasp {
namespace {

cv::Mat mask_of(rust::Slice<const float> a, rust::Slice<const float> b, int32_t rows, int32_t cols,
                float lo, float hi) {
  if (rows <= 0 || cols <= 0) throw std::invalid_argument("image size must be positive");
  size_t n = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  if (a.size() != n || b.size() != n) throw std::invalid_argument("image slices do not match rows x cols");
  // Zero-copy views over the Rust slices (read only; OpenCV needs a non-const pointer).
  cv::Mat ma(rows, cols, CV_32F, const_cast<float*>(a.data()));
  cv::Mat mb(rows, cols, CV_32F, const_cast<float*>(b.data()));
  cv::Mat diff;
  cv::absdiff(ma, mb, diff);
  cv::Mat above, below;
  cv::threshold(diff, above, lo, 1.0, cv::THRESH_BINARY);
  cv::threshold(diff, below, hi, 1.0, cv::THRESH_BINARY_INV);
  // THRESH_BINARY_INV keeps diff <= hi; strict upper bound: drop diff == hi.
  cv::Mat at_hi = (diff == hi);
  cv::Mat both;
  cv::multiply(above, below, both);
  cv::Mat mask;
  both.convertTo(mask, CV_8U, 255.0);
  mask.setTo(0, at_hi);
  return mask;
}

}  // namespace

uint64_t count_changed(rust::Slice<const float> a, rust::Slice<const float> b, int32_t rows,
                       int32_t cols, float lo, float hi) {
  return static_cast<uint64_t>(cv::countNonZero(mask_of(a, b, rows, cols, lo, hi)));
}

rust::Vec<uint8_t> change_mask(rust::Slice<const float> a, rust::Slice<const float> b,
                               int32_t rows, int32_t cols, float lo, float hi) {
  cv::Mat m = mask_of(a, b, rows, cols, lo, hi);
  rust::Vec<uint8_t> out;
  out.reserve(m.total());
  for (int r = 0; r < m.rows; ++r) {
    const uint8_t* row = m.ptr<uint8_t>(r);
    for (int c = 0; c < m.cols; ++c) out.push_back(row[c]);
  }
  return out;
}

}  // namespace pushgrasp
