#pragma once
// One traversal's scene (the world plus that traversal's parked cars) with a 2-D grid index over the ground
// plane, and exact ray casting: analytic road/sidewalk planes and curb faces, then only the objects in the
// grid cells the ray crosses (no scan over all objects per pixel).
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "sim/world.h"

namespace sd::sim {

struct Hit {
  enum Kind : std::uint8_t { kSky, kRoad, kRaised, kCurb, kObject };
  Kind kind = kSky;
  double t = 0;                ///< ray parameter at the hit (P = o + t d)
  Eigen::Vector3d p{0, 0, 0};  ///< hit point (ENU)
  Eigen::Vector3d n{0, 0, 1};  ///< surface normal
  cv::Vec3f albedo{0, 0, 0};   ///< BGR 0..255 (objects; the renderer colours the ground itself)
  bool lit_window = false;     ///< a window that glows at night
  Material mat = Material::kFacade;
  GroundInfo g;       ///< road coordinates (ground hits)
  PaintSample paint;  ///< paint at the hit (road hits)
};

class Scene {
 public:
  /// The world plus the parked cars drawn from traversal_seed.
  Scene(std::shared_ptr<const World> world, std::uint64_t traversal_seed);

  /// Nearest surface along o + t d, t in (0, t_max]; kSky when nothing is hit.
  Hit cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_max = 2000) const;

  const World& world() const { return *world_; }
  const std::vector<Box>& cars() const { return cars_; }

 private:
  void index();
  bool hitBox(const Box& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_best, Hit& h) const;
  bool hitBillboard(const Billboard& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_best,
                    Hit& h) const;
  Hit castGround(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const;

  std::shared_ptr<const World> world_;
  std::vector<Box> boxes_;  // world boxes then cars
  std::vector<Box> cars_;
  double cell_ = 5.0, x0_ = 0, y0_ = 0, z_top_ = 0;
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> cell_start_, items_;  // CSR; item = index, top bit set for billboards
};

}  // namespace sd::sim
