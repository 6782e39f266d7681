#pragma once
// The static street world built from WorldOptions and a seed: road geometry, building boxes with their own
// facade textures, street-light poles, tree billboards; and the parked cars of one traversal (their placement
// is drawn from the traversal's own seed, so it differs between the database drive and the live drive).
#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "core/geo_pose.h"
#include "core/geodesy.h"
#include "sim/rng.h"
#include "sim/road.h"
#include "sim/sim_options.h"
#include "sim/textures.h"

namespace sd::sim {

enum class Material : std::uint8_t { kFacade, kRoof, kCarBody, kCarGlass, kWheel, kPole, kLamp };

/// An upright box turned about the vertical: local x along `ex`, local y along `ey` (both horizontal).
struct Box {
  Eigen::Vector2d c{0, 0};
  Eigen::Vector2d ex{1, 0}, ey{0, -1};
  double hx = 1, hy = 1, z0 = 0, z1 = 1;
  Material mat = Material::kFacade;
  int texture = -1;  ///< facade texture index (kFacade)
  cv::Vec3f colour{128, 128, 128};
};

/// A vertical textured quad with alpha: centre c, horizontal axis e, half width hw.
struct Billboard {
  Eigen::Vector2d c{0, 0}, e{1, 0};
  double hw = 1, z0 = 0, z1 = 1;
  int texture = 0;
};

struct Lamp {
  Eigen::Vector3d pos{0, 0, 0};  ///< light source position (ENU)
  double station = 0;
};

class World {
 public:
  World(const WorldOptions& opt, std::uint64_t seed);

  const WorldOptions& options() const { return road_.options(); }
  const RoadGeometry& road() const { return road_; }
  const LocalEnu& enu() const { return enu_; }
  std::uint64_t seed() const { return seed_; }

  const std::vector<Box>& boxes() const { return boxes_; }
  const std::vector<Billboard>& billboards() const { return billboards_; }
  const std::vector<FacadeTexture>& facades() const { return facades_; }
  const std::vector<cv::Mat>& trees() const { return trees_; }
  const std::vector<Lamp>& lamps() const { return lamps_; }  ///< sorted by station

  /// Parked cars (boxes) of one traversal, drawn from its seed.
  std::vector<Box> parkedCars(std::uint64_t traversal_seed) const;

  /// ENU position (x, y from lat/lon; z = alt_m, the height above the road) of a pose.
  Eigen::Vector3d toEnu(const GeoPose& pose) const;
  /// Latitude/longitude of an ENU point (its height goes into alt_m by the caller).
  LatLon toGeo(double x, double y) const;
  /// The pose of a camera at station s, offset d, at height h, looking along the road plus the angles.
  GeoPose poseOnRoad(double s, double d, double height_m, double heading_offset_deg, double pitch_deg,
                     double roll_deg) const;

 private:
  void addBuildings(Rng& r);
  void addPolesAndTrees(Rng& r);

  RoadGeometry road_;
  LocalEnu enu_;
  std::uint64_t seed_;
  std::vector<Box> boxes_;
  std::vector<Billboard> billboards_;
  std::vector<FacadeTexture> facades_;
  std::vector<cv::Mat> trees_;
  std::vector<Lamp> lamps_;
};

}  // namespace sd::sim
