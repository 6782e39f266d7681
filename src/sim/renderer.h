#pragma once
// Exact per-pixel ray casting of a Scene: a pinhole camera at any GeoPose, or an equirectangular 360 degree
// panorama; lighting and weather by ConditionOptions; a depth image and the visible-paint truth. Parallel
// over rows with TBB; every pixel depends only on its own ray, so the output does not depend on thread order.
#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geo_pose.h"
#include "sim/scene.h"
#include "sim/sim_options.h"

namespace sd::sim {

struct RenderOutput {
  cv::Mat image;  ///< CV_8UC3 BGR, with the condition's lighting and weather and the camera effects
  cv::Mat depth;  ///< CV_32F metres: z-depth (perspective) or range (panorama); 0 where the ray meets the sky
  cv::Mat marker;  ///< CV_8U Marker class of the paint visible at the pixel (paint geometry, any condition)
};

class Renderer {
 public:
  explicit Renderer(const Scene& scene) : scene_(scene) {}

  /// A perspective frame. frame_seed keys the per-frame random effects (noise, rain streaks).
  RenderOutput render(const GeoPose& pose, const CameraIntrinsics& K, const ConditionOptions& cond,
                      std::uint64_t frame_seed) const;
  /// An equirectangular panorama width x width/2 centred on pose.heading_deg (column W/2 looks along it).
  RenderOutput renderPanorama(const GeoPose& pose, int width, const ConditionOptions& cond,
                              std::uint64_t frame_seed) const;

  /// Pixel of an ENU point in a perspective camera; false when it lies behind the camera.
  static bool project(const World& world, const GeoPose& pose, const CameraIntrinsics& K,
                      const Eigen::Vector3d& enu, cv::Point2d& px, double* z_depth = nullptr);

  const Scene& scene() const { return scene_; }

 private:
  struct Light;
  Light light(const ConditionOptions& c) const;
  cv::Vec3f shade(const Hit& h, const Eigen::Vector3d& dir_unit, double range, const Light& L) const;
  cv::Vec3f groundAlbedo(const Hit& h, const Light& L) const;

  const Scene& scene_;
};

}  // namespace sd::sim
