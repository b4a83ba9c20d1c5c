#include "pushgrasp/cpp/pcl_shim.h"

#include <pcl/features/integral_image_normal.h>
#include <pcl/common/centroid.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace pushgrasp {
namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr to_cloud(rust::Slice<const float> xyz) {
  if (xyz.size() % 3 != 0) throw std::invalid_argument("cloud length is not a multiple of 3");
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->resize(xyz.size() / 3);
  for (size_t i = 0; i < cloud->size(); ++i) {
    auto& p = (*cloud)[i];
    p.x = xyz[3 * i];
    p.y = xyz[3 * i + 1];
    p.z = xyz[3 * i + 2];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      throw std::invalid_argument("cloud point " + std::to_string(i) + " is not finite");
    }
  }
  return cloud;
}

rust::Vec<float> flatten(const pcl::PointCloud<pcl::PointXYZ>& out) {
  rust::Vec<float> v;
  v.reserve(out.size() * 3);
  for (const auto& p : out) {
    v.push_back(p.x);
    v.push_back(p.y);
    v.push_back(p.z);
  }
  return v;
}

rust::Vec<float> flatten(const pcl::PointCloud<pcl::Normal>& normals) {
  rust::Vec<float> v;
  v.reserve(normals.size() * 4);
  for (const auto& n : normals) {
    v.push_back(n.normal_x);
    v.push_back(n.normal_y);
    v.push_back(n.normal_z);
    v.push_back(n.curvature);
  }
  return v;
}

}  // namespace

rust::Vec<float> statistical_outlier_removal(rust::Slice<const float> xyz, int32_t k, float std_mul) {
  if (k < 1) throw std::invalid_argument("outlier removal needs k >= 1 neighbours");
  if (!(std_mul > 0.0f)) throw std::invalid_argument("outlier std multiplier must be > 0");
  auto cloud = to_cloud(xyz);
  pcl::PointCloud<pcl::PointXYZ> out;
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(cloud);
  sor.setMeanK(k);
  sor.setStddevMulThresh(std_mul);
  sor.filter(out);
  return flatten(out);
}

rust::Vec<float> integral_image_normals(rust::Slice<const float> xyz, int32_t width, int32_t height,
                                        std::array<float, 3> viewpoint, float max_depth_change,
                                        float smoothing) {
  if (width < 2 || height < 2) throw std::invalid_argument("integral-image normals need an organised cloud");
  if (xyz.size() != static_cast<size_t>(width) * height * 3) {
    throw std::invalid_argument("organised cloud size does not match width x height");
  }
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(width, height);
  cloud->is_dense = false;
  for (size_t i = 0; i < cloud->size(); ++i) {
    auto& p = (*cloud)[i];
    p.x = xyz[3 * i];
    p.y = xyz[3 * i + 1];
    p.z = xyz[3 * i + 2];
  }
  pcl::IntegralImageNormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setNormalEstimationMethod(ne.AVERAGE_3D_GRADIENT);
  ne.setMaxDepthChangeFactor(max_depth_change);
  ne.setNormalSmoothingSize(smoothing);
  ne.setViewPoint(viewpoint[0], viewpoint[1], viewpoint[2]);
  ne.setInputCloud(cloud);
  pcl::PointCloud<pcl::Normal> normals;
  ne.compute(normals);
  return flatten(normals);
}

rust::Vec<float> voxel_filter(rust::Slice<const float> xyz, float leaf) {
  if (!(leaf > 0.0f)) throw std::invalid_argument("voxel leaf size must be > 0");
  auto cloud = to_cloud(xyz);
  pcl::PointCloud<pcl::PointXYZ> out;
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(cloud);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.filter(out);
  return flatten(out);
}

struct NormalEstimator::Impl {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  pcl::search::KdTree<pcl::PointXYZ> tree{false};  // unsorted: the normal ignores the order
  float radius;
  std::array<float, 3> viewpoint;
};

NormalEstimator::NormalEstimator() : impl(std::make_unique<Impl>()) {}
NormalEstimator::~NormalEstimator() = default;

std::unique_ptr<NormalEstimator> normal_estimator(rust::Slice<const float> xyz, float radius,
                                                  std::array<float, 3> viewpoint) {
  if (!(radius > 0.0f)) throw std::invalid_argument("normal radius must be > 0");
  auto e = std::make_unique<NormalEstimator>();
  auto& m = *e->impl;
  m.cloud = to_cloud(xyz);
  m.radius = radius;
  m.viewpoint = viewpoint;
  if (!m.cloud->empty()) m.tree.setInputCloud(m.cloud);
  return e;
}

rust::Vec<float> estimate_normals_range(const NormalEstimator& estimator, size_t start, size_t end) {
  const auto& e = *estimator.impl;
  if (start > end || end > e.cloud->size()) throw std::out_of_range("normal range outside the cloud");
  // NormalEstimation::computeFeature, point by point (the same calls, the same order).
  const float nan = std::numeric_limits<float>::quiet_NaN();
  rust::Vec<float> v;
  v.reserve((end - start) * 4);
  pcl::Indices nn;
  std::vector<float> d2;
  Eigen::Matrix3f covariance;
  Eigen::Vector4f centroid;
  for (size_t i = start; i < end; ++i) {
    const auto& p = (*e.cloud)[i];
    float nx = nan, ny = nan, nz = nan, curvature = nan;
    if (e.tree.radiusSearch(p, e.radius, nn, d2) >= 3 &&
        pcl::computeMeanAndCovarianceMatrix(*e.cloud, nn, covariance, centroid) != 0) {
      pcl::solvePlaneParameters(covariance, nx, ny, nz, curvature);
      pcl::flipNormalTowardsViewpoint(p, e.viewpoint[0], e.viewpoint[1], e.viewpoint[2], nx, ny, nz);
    }
    v.push_back(nx);
    v.push_back(ny);
    v.push_back(nz);
    v.push_back(curvature);
  }
  return v;
}

}  // namespace pushgrasp
