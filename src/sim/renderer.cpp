#include "sim/renderer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/rotation.h"
#include "core/units.h"
#include "sim/conditions.h"
#include "sim/rng.h"

namespace sd::sim {

namespace {
const cv::Vec3f kWhitePaint(235, 235, 240);
const cv::Vec3f kYellowPaint(40, 200, 230);

cv::Vec3f mix(const cv::Vec3f& a, const cv::Vec3f& b, float t) { return a * (1 - t) + b * t; }
float smooth01(double x) {
  const double t = std::clamp(x, 0.0, 1.0);
  return static_cast<float>(t * t * (3 - 2 * t));
}
}  // namespace

struct Renderer::Light {
  ConditionOptions c;
  Eigen::Vector3d sun{0, 0, 1};
  double norm = 1;   // makes a horizontal surface in daylight come out at its albedo
  double day = 1;    // share of daylight left at night
  double fog_k = 0;  // extinction per metre
  cv::Vec3f fog_colour{185, 185, 185};
  cv::Vec3f tint{1, 1, 1};
  Eigen::Vector3d head_pos{0, 0, 0}, head_dir{0, 1, 0};
  bool headlights = false;
  std::uint64_t wear_seed = 0, snow_seed = 0, ground_seed = 0;
};

cv::Vec3f Renderer::groundAlbedo(const Hit& h, const Light& L) const {
  const RoadGeometry& road = scene_.world().road();
  const double x = h.p.x(), y = h.p.y();
  const std::uint64_t gs = L.ground_seed;
  cv::Vec3f col;
  if (h.kind == Hit::kCurb) {
    col = cv::Vec3f(165, 165, 168);
  } else if (h.kind == Hit::kRaised) {
    if (h.g.sidewalk) {
      const double joint = std::fmod(std::abs(h.g.s), 1.5);
      const float n =
          static_cast<float>(valueNoise(gs + 1, x / 0.7, y / 0.7) * 16 - 8 +
                             unitFromHash(hashCombine(gs, static_cast<std::uint64_t>(std::floor(x * 25)),
                                                      static_cast<std::uint64_t>(std::floor(y * 25)))) *
                                 10 -
                             5);
      col = joint < 0.03 ? cv::Vec3f(105, 107, 110) : cv::Vec3f(148 + n, 150 + n, 153 + n);
    } else {
      const float n = static_cast<float>(valueNoise(gs + 2, x / 1.3, y / 1.3) * 30 - 15);
      col = cv::Vec3f(55 + n * 0.5f, 100 + n, 75 + n * 0.6f);
    }
  } else {
    const float big = static_cast<float>(valueNoise(gs + 3, x / 2.5, y / 2.5) * 18 - 9);
    const float fine =
        static_cast<float>(unitFromHash(hashCombine(gs, static_cast<std::uint64_t>(std::floor(x * 30)),
                                                    static_cast<std::uint64_t>(std::floor(y * 30)))) *
                               20 -
                           10);
    const float patch = valueNoise(gs + 4, x / 7.0, y / 7.0) > 0.78 ? -12.f : 0.f;
    const float v = 82 + big + fine + patch;
    col = cv::Vec3f(v + 3, v + 1, v - 1);
    if (h.paint.marker != kNoMarker && h.paint.coverage > 0) {
      float cov = static_cast<float>(h.paint.coverage);
      if (L.c.wear > 0) {
        const double w = 0.65 * valueNoise(L.wear_seed, x / 0.9, y / 0.9) +
                         0.35 * valueNoise(L.wear_seed + 1, x / 0.12, y / 0.12);
        if (L.c.wear >= 1.0 || w < L.c.wear) cov = 0;
        col += cv::Vec3f(8, 8, 8) * static_cast<float>(h.paint.coverage);  // a faint residue where paint was
      }
      const cv::Vec3f paint = markerIsYellow(h.paint.marker) ? kYellowPaint : kWhitePaint;
      const float grime = fine * 0.4f;
      col = mix(col, paint + cv::Vec3f(grime, grime, grime), cov);
    }
    if (L.c.rain > 0) col *= static_cast<float>(1.0 - 0.3 * L.c.rain);  // wet asphalt is darker
  }
  if (L.c.snow > 0) {
    const double sn =
        0.7 * valueNoise(L.snow_seed, x / 1.5, y / 1.5) + 0.3 * valueNoise(L.snow_seed + 1, x / 0.2, y / 0.2);
    float cover = smooth01((L.c.snow * 1.25 - sn) * 6.0);
    if (h.kind == Hit::kRoad) {  // wheel tracks of earlier traffic: thinner, greyer snow
      const double lw = road.options().lane_width_m;
      const double ad = std::abs(h.g.d);
      const double in_lane = std::fmod(ad, lw) - lw / 2;
      const double track =
          ad < road.travelHalfWidth() ? std::exp(-std::pow((std::abs(in_lane) - 0.8) / 0.22, 2)) : 0.0;
      cover *= static_cast<float>(1.0 - 0.4 * track * valueNoise(L.snow_seed + 3, x / 2.0, y / 2.0) * 1.6);
    }
    const float sv = static_cast<float>(228 + valueNoise(L.snow_seed + 2, x / 0.3, y / 0.3) * 14 - 7);
    col = mix(col, cv::Vec3f(sv, sv - 1, sv - 3), cover);
  }
  return col;
}

cv::Vec3f Renderer::shade(const Hit& h, const Eigen::Vector3d& dir, double range, const Light& L) const {
  const ConditionOptions& c = L.c;
  cv::Vec3f col;
  if (h.kind == Hit::kSky) {
    const float e = static_cast<float>(std::clamp(dir.z(), 0.0, 1.0));
    const cv::Vec3f horizon(220, 200, 175), zenith(200, 140, 80);
    col = mix(horizon, zenith, std::sqrt(e)) * static_cast<float>(L.day * c.exposure);
    col += cv::Vec3f(28, 16, 10) * static_cast<float>(c.night * (1 - e));  // city glow at night
    if (L.fog_k > 0) col = mix(col, L.fog_colour, static_cast<float>(std::min(1.0, c.fog * 1.5)));
    if (c.rain > 0)
      col = mix(col, cv::Vec3f(150, 150, 150) * static_cast<float>(L.day * c.exposure),
                static_cast<float>(0.6 * c.rain));
    return col.mul(L.tint);
  }
  const cv::Vec3f albedo = h.kind == Hit::kObject ? h.albedo : groundAlbedo(h, L);
  const double ndl = std::max(0.0, h.n.dot(L.sun));
  double light = (0.5 + 0.5 * ndl) / L.norm * L.day;
  cv::Vec3f artificial(0, 0, 0);
  if (c.night > 0) {
    if (L.headlights) {
      const Eigen::Vector3d v = h.p - L.head_pos;
      const double r = v.norm();
      const double ca = v.dot(L.head_dir) / std::max(r, 1e-6);
      const double cone =
          smooth01((ca - std::cos(28 * kDegToRad)) / (std::cos(12 * kDegToRad) - std::cos(28 * kDegToRad)));
      const double facing = h.kind == Hit::kObject ? std::max(0.0, -h.n.dot(v) / std::max(r, 1e-6)) : 1.0;
      const double i = c.night * c.headlights * 1.6 * cone * facing / (1 + (r / 14) * (r / 14));
      artificial += cv::Vec3f(0.9f, 0.97f, 1.0f) * static_cast<float>(i);
    }
    if (c.street_lights > 0) {
      const auto& lamps = scene_.world().lamps();
      const double s = h.kind == Hit::kObject ? scene_.world().road().ground(h.p.x(), h.p.y()).s : h.g.s;
      auto it = std::lower_bound(lamps.begin(), lamps.end(), s - 45.0,
                                 [](const Lamp& l, double v) { return l.station < v; });
      double i = 0;
      for (; it != lamps.end() && it->station < s + 45.0; ++it) {
        const Eigen::Vector3d v = it->pos - h.p;
        const double r = v.norm();
        const double ndl2 = std::max(0.0, h.n.dot(v) / std::max(r, 1e-6));
        i += ndl2 * 1.3 / (1 + (r / 7) * (r / 7));
      }
      artificial += cv::Vec3f(0.65f, 0.85f, 1.0f) * static_cast<float>(i * c.night * c.street_lights);
    }
  }
  col =
      albedo.mul(cv::Vec3f(static_cast<float>(light), static_cast<float>(light), static_cast<float>(light)) +
                 artificial) *
      static_cast<float>(c.exposure);
  if (c.night > 0 && h.kind == Hit::kObject) {
    if (h.mat == Material::kLamp)
      col = mix(col, cv::Vec3f(200, 240, 255), static_cast<float>(c.night * std::min(1.0, c.street_lights)));
    if (h.lit_window) col += cv::Vec3f(50, 140, 210) * static_cast<float>(c.night * 0.8);
  }
  if (c.rain > 0)
    col = mix(col, cv::Vec3f(120, 120, 120) * static_cast<float>(L.day * c.exposure),
              static_cast<float>(0.15 * c.rain));
  if (L.fog_k > 0) {
    const float tr = static_cast<float>(std::exp(-L.fog_k * range));
    col = col * tr + L.fog_colour * (1 - tr);
  }
  return col.mul(L.tint);
}

Renderer::Light Renderer::light(const ConditionOptions& cond) const {
  const World& world = scene_.world();
  Light L;
  L.c = cond;
  const double el = cond.sun_elevation_deg * kDegToRad, az = cond.sun_azimuth_deg * kDegToRad;
  L.sun = Eigen::Vector3d(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
  L.norm = 0.5 + 0.5 * std::max(0.05, L.sun.z());
  L.day = 1.0 - 0.94 * cond.night;
  L.fog_k = cond.fog * 3.0 / cond.fog_visibility_m;
  const float fog_v = static_cast<float>((185.0 * L.day + 35.0 * cond.night) * cond.exposure);
  L.fog_colour = cv::Vec3f(fog_v, fog_v, fog_v);
  L.tint =
      cv::Vec3f(static_cast<float>(1 - 0.18 * cond.warmth), 1.0f, static_cast<float>(1 + 0.12 * cond.warmth));
  L.wear_seed = hashCombine(world.seed(), hashName("wear"));
  L.snow_seed = hashCombine(world.seed(), hashName("snow"));
  L.ground_seed = hashCombine(world.seed(), hashName("ground"));
  return L;
}

RenderOutput Renderer::render(const GeoPose& pose, const CameraIntrinsics& K, const ConditionOptions& cond,
                              std::uint64_t frame_seed) const {
  const World& world = scene_.world();
  Light L = light(cond);
  const Eigen::Matrix3d R = cameraToEnu(pose.heading_deg, pose.pitch_deg, pose.roll_deg);
  const Eigen::Vector3d o = world.toEnu(pose);
  L.headlights = cond.night > 0 && cond.headlights > 0;
  L.head_pos = Eigen::Vector3d(o.x(), o.y(), 0.7);
  L.head_dir = cameraToEnu(pose.heading_deg, -4.0, 0).col(2);

  RenderOutput out;
  out.image.create(K.height, K.width, CV_8UC3);
  out.depth.create(K.height, K.width, CV_32F);
  out.marker.create(K.height, K.width, CV_8U);
  tbb::parallel_for(tbb::blocked_range<int>(0, K.height), [&](const tbb::blocked_range<int>& rows) {
    for (int v = rows.begin(); v != rows.end(); ++v) {
      auto* img = out.image.ptr<cv::Vec3b>(v);
      auto* dep = out.depth.ptr<float>(v);
      auto* mk = out.marker.ptr<uchar>(v);
      const double yc = (v - K.cy) / K.fy;
      for (int u = 0; u < K.width; ++u) {
        const double xc = (u - K.cx) / K.fx;
        const Eigen::Vector3d d = R.col(0) * xc + R.col(1) * yc + R.col(2);  // camera z = 1: t is the z-depth
        const Hit h = scene_.cast(o, d);
        const double dn = d.norm();
        const cv::Vec3f c = shade(h, d / dn, h.kind == Hit::kSky ? 1e9 : h.t * dn, L);
        img[u] = cv::Vec3b(cv::saturate_cast<uchar>(c[0]), cv::saturate_cast<uchar>(c[1]),
                           cv::saturate_cast<uchar>(c[2]));
        dep[u] = h.kind == Hit::kSky ? 0.f : static_cast<float>(h.t);
        mk[u] = (h.kind == Hit::kRoad && h.paint.coverage >= 0.5) ? static_cast<uchar>(h.paint.marker) : 0;
      }
    }
  });
  applyCameraEffects(out.image, cond, frame_seed);
  return out;
}

RenderOutput Renderer::renderPanorama(const GeoPose& pose, int width, const ConditionOptions& cond,
                                      std::uint64_t frame_seed) const {
  // A panorama is a camera without headlights; everything else is lit as for a frame.
  ConditionOptions c = cond;
  c.headlights = 0;
  const World& world = scene_.world();
  const Light L = light(c);
  const Eigen::Vector3d o = world.toEnu(pose);
  const int W = width, H = width / 2;
  std::vector<double> sin_az(W), cos_az(W);
  for (int u = 0; u < W; ++u) {
    const double azim = (pose.heading_deg + ((u + 0.5) / W - 0.5) * 360.0) * kDegToRad;
    sin_az[u] = std::sin(azim);
    cos_az[u] = std::cos(azim);
  }
  RenderOutput out;
  out.image.create(H, W, CV_8UC3);
  out.depth.create(H, W, CV_32F);
  out.marker.create(H, W, CV_8U);
  tbb::parallel_for(tbb::blocked_range<int>(0, H), [&](const tbb::blocked_range<int>& rows) {
    for (int v = rows.begin(); v != rows.end(); ++v) {
      auto* img = out.image.ptr<cv::Vec3b>(v);
      auto* dep = out.depth.ptr<float>(v);
      auto* mk = out.marker.ptr<uchar>(v);
      const double elev = (90.0 - (v + 0.5) * 180.0 / H) * kDegToRad;
      const double ce = std::cos(elev), se = std::sin(elev);
      for (int u = 0; u < W; ++u) {
        const Eigen::Vector3d d(sin_az[u] * ce, cos_az[u] * ce, se);
        const Hit h = scene_.cast(o, d);
        const cv::Vec3f col = shade(h, d, h.kind == Hit::kSky ? 1e9 : h.t, L);
        img[u] = cv::Vec3b(cv::saturate_cast<uchar>(col[0]), cv::saturate_cast<uchar>(col[1]),
                           cv::saturate_cast<uchar>(col[2]));
        dep[u] = h.kind == Hit::kSky ? 0.f : static_cast<float>(h.t);
        mk[u] = (h.kind == Hit::kRoad && h.paint.coverage >= 0.5) ? static_cast<uchar>(h.paint.marker) : 0;
      }
    }
  });
  applyCameraEffects(out.image, c, frame_seed);
  return out;
}

bool Renderer::project(const World& world, const GeoPose& pose, const CameraIntrinsics& K,
                       const Eigen::Vector3d& enu, cv::Point2d& px, double* z_depth) {
  const Eigen::Matrix3d R = cameraToEnu(pose.heading_deg, pose.pitch_deg, pose.roll_deg);
  const Eigen::Vector3d pc = R.transpose() * (enu - world.toEnu(pose));
  if (z_depth) *z_depth = pc.z();
  if (pc.z() <= 1e-6) return false;
  px = cv::Point2d(K.fx * pc.x() / pc.z() + K.cx, K.fy * pc.y() / pc.z() + K.cy);
  return true;
}

}  // namespace sd::sim
