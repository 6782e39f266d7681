#include "sim/world.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/units.h"

namespace sd::sim {

namespace {
Eigen::Vector2d fwdDeg(double h) { return {std::sin(h * kDegToRad), std::cos(h * kDegToRad)}; }
Eigen::Vector2d rightDeg(double h) { return {std::cos(h * kDegToRad), -std::sin(h * kDegToRad)}; }

Box orientedBox(const Eigen::Vector2d& c, double heading_deg, double hx, double hy, double z0, double z1,
                Material m, cv::Vec3f colour) {
  Box b;
  b.c = c;
  b.ex = fwdDeg(heading_deg);
  b.ey = rightDeg(heading_deg);
  b.hx = hx;
  b.hy = hy;
  b.z0 = z0;
  b.z1 = z1;
  b.mat = m;
  b.colour = colour;
  return b;
}
}  // namespace

World::World(const WorldOptions& opt, std::uint64_t seed)
    : road_(opt), enu_(opt.origin_lat_deg, opt.origin_lon_deg, 0.0), seed_(seed) {
  Rng r(hashCombine(seed, hashName("world")));
  addBuildings(r);
  addPolesAndTrees(r);
}

void World::addBuildings(Rng& r) {
  const WorldOptions& o = road_.options();
  const double band = o.cross_road_width_m / 2 + o.sidewalk_width_m + 1.0;
  for (int side : {-1, 1}) {
    double s = -45;
    while (s < road_.length() + 70) {
      const double w = r.uniform(8, 22);
      if (std::abs(s + w / 2 - o.intersection_station_m) < band + w / 2) {  // keep the cross street free
        s = o.intersection_station_m + band + r.uniform(0, 2);
        continue;
      }
      const double setback = r.chance(0.15) ? r.uniform(2, 5) : r.uniform(0, 1.2);
      const double depth = r.uniform(10, 20);
      const double height = r.uniform(o.building_min_height_m, o.building_max_height_m);
      const double sc = s + w / 2;
      const double off = road_.halfWidth() + o.sidewalk_width_m + setback + depth / 2;
      const double h = road_.headingDegAt(sc);
      Box b =
          orientedBox(road_.pointAt(sc, side * off), h, w / 2, depth / 2, 0.0, height, Material::kFacade, {});
      b.texture = static_cast<int>(facades_.size());
      facades_.push_back(
          makeFacade(hashCombine(seed_, hashName("facade"), facades_.size()), w, height, o.texture_px_per_m));
      boxes_.push_back(b);
      s += w + (r.chance(0.2) ? r.uniform(2, 6) : r.uniform(0, 0.4));
    }
  }
}

void World::addPolesAndTrees(Rng& r) {
  const WorldOptions& o = road_.options();
  const double curb = road_.halfWidth();
  auto nearCross = [&](double s, double margin) {
    return std::abs(s - o.intersection_station_m) < o.cross_road_width_m / 2 + margin;
  };
  if (o.pole_spacing_m > 0) {
    int k = 0;
    for (double s = -30; s < road_.length() + 40; s += o.pole_spacing_m, ++k) {
      for (int side : {-1, 1}) {
        const double ss = s + (side > 0 ? 0 : o.pole_spacing_m / 2);
        if (nearCross(ss, 2)) continue;
        const double h = road_.headingDegAt(ss);
        const double d = side * (curb + 0.5);
        const Eigen::Vector2d base = road_.pointAt(ss, d);
        const cv::Vec3f grey(70, 72, 75);
        boxes_.push_back(orientedBox(base, h, 0.11, 0.11, 0, 7.2, Material::kPole, grey));
        const Eigen::Vector2d arm_c = road_.pointAt(ss, d - side * 1.1);
        boxes_.push_back(orientedBox(arm_c, h, 0.06, 1.1, 7.0, 7.12, Material::kPole, grey));
        const Eigen::Vector2d head = road_.pointAt(ss, d - side * 2.1);
        boxes_.push_back(
            orientedBox(head, h, 0.3, 0.16, 6.85, 7.0, Material::kLamp, cv::Vec3f(150, 150, 150)));
        lamps_.push_back({Eigen::Vector3d(head.x(), head.y(), 6.8), ss});
      }
    }
    std::sort(lamps_.begin(), lamps_.end(),
              [](const Lamp& a, const Lamp& b) { return a.station < b.station; });
  }
  if (o.tree_spacing_m > 0) {
    for (int v = 0; v < 6; ++v)
      trees_.push_back(makeTree(hashCombine(seed_, hashName("tree"), v), 4.0, 7.0, o.texture_px_per_m));
    for (int side : {-1, 1}) {
      for (double s = -30 + r.uniform(0, o.tree_spacing_m); s < road_.length() + 40;
           s += o.tree_spacing_m * r.uniform(0.7, 1.3)) {
        if (nearCross(s, 4) || r.chance(0.2)) continue;
        const double h = road_.headingDegAt(s);
        const Eigen::Vector2d c = road_.pointAt(s, side * (curb + o.sidewalk_width_m * 0.65));
        const double scale = r.uniform(0.8, 1.2);
        const int tex = r.uniformInt(0, static_cast<int>(trees_.size()) - 1);
        // Two crossed quads: a tree keeps its width from every side.
        for (double rot : {45.0, -45.0}) {
          Billboard b;
          b.c = c;
          b.e = fwdDeg(h + rot);
          b.hw = 2.0 * scale;
          b.z0 = 0;
          b.z1 = 7.0 * scale;
          b.texture = tex;
          billboards_.push_back(b);
        }
      }
    }
  }
}

std::vector<Box> World::parkedCars(std::uint64_t traversal_seed) const {
  const WorldOptions& o = road_.options();
  std::vector<Box> cars;
  if (o.parking_width_m < 1.8) return cars;
  Rng r(hashCombine(seed_, hashName("cars"), traversal_seed));
  static const cv::Vec3f palette[] = {{40, 40, 150}, {120, 60, 30},   {60, 60, 60},  {30, 30, 35},
                                      {50, 100, 50}, {150, 150, 150}, {110, 90, 80}, {30, 70, 110},
                                      {90, 40, 40},  {70, 110, 140}};
  const double slot = 6.5;
  const double clear = o.cross_road_width_m / 2 + o.crosswalk_length_m + 6;
  for (int side : {-1, 1}) {
    for (double s = -30; s < road_.length() + 30; s += slot) {
      const double sc = s + r.uniform(-0.8, 0.8);
      const bool take = r.chance(o.parked_car_probability);
      const int colour = r.uniformInt(0, 9);
      const double len = r.uniform(4.2, 4.9), wid = r.uniform(1.75, 1.9), hgt = r.uniform(1.4, 1.6);
      const double yaw = r.uniform(-2, 2), lat = r.uniform(-0.15, 0.15);
      if (!take || std::abs(sc - o.intersection_station_m) < clear) continue;
      const double h = road_.headingDegAt(sc) + yaw + (side < 0 ? 180.0 : 0.0);
      const Eigen::Vector2d c =
          road_.pointAt(sc, side * (road_.travelHalfWidth() + o.parking_width_m / 2 + 0.05) + lat);
      const cv::Vec3f body = palette[colour];
      cars.push_back(
          orientedBox(c, h, len / 2 - 0.45, wid / 2 - 0.08, 0.0, 0.33, Material::kWheel, {25, 25, 28}));
      cars.push_back(orientedBox(c, h, len / 2, wid / 2, 0.33, hgt - 0.5, Material::kCarBody, body));
      const Eigen::Vector2d cab = c - fwdDeg(h) * 0.25;
      cars.push_back(
          orientedBox(cab, h, len * 0.27, wid / 2 - 0.1, hgt - 0.5, hgt, Material::kCarGlass, {55, 45, 40}));
    }
  }
  return cars;
}

Eigen::Vector3d World::toEnu(const GeoPose& p) const {
  const Eigen::Vector3d v = enu_.toEnu(p.lat_deg, p.lon_deg, 0.0);
  return {v.x(), v.y(), p.alt_m};
}

LatLon World::toGeo(double x, double y) const { return enu_.toGeo(Eigen::Vector3d(x, y, 0.0)); }

GeoPose World::poseOnRoad(double s, double d, double height_m, double heading_offset_deg, double pitch_deg,
                          double roll_deg) const {
  const Eigen::Vector2d p = road_.pointAt(s, d);
  const LatLon ll = toGeo(p.x(), p.y());
  GeoPose g;
  g.lat_deg = ll.lat_deg;
  g.lon_deg = ll.lon_deg;
  g.alt_m = height_m;
  g.heading_deg = wrap360(road_.headingDegAt(s) + heading_offset_deg);
  g.pitch_deg = pitch_deg;
  g.roll_deg = roll_deg;
  return g;
}

}  // namespace sd::sim
