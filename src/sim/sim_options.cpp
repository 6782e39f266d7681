#include "sim/sim_options.h"

#include <cmath>
#include <numbers>

namespace sd::sim {

namespace {
bool in(double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; }
}  // namespace

double WorldOptions::roadLength() const {
  return straight1_m + curve_radius_m * std::abs(curve_angle_deg) * std::numbers::pi / 180.0 + straight2_m;
}

std::string WorldOptions::check() const {
  if (!in(origin_lat_deg, -85, 85)) return "origin_lat_deg must be in [-85, 85]";
  if (!in(origin_lon_deg, -180, 180)) return "origin_lon_deg must be in [-180, 180]";
  if (!in(road_heading_deg, -360, 360)) return "road_heading_deg must be in [-360, 360]";
  if (!in(straight1_m, 20, 5000)) return "straight1_m must be in [20, 5000]";
  if (!in(straight2_m, 0, 5000)) return "straight2_m must be in [0, 5000]";
  if (!in(curve_radius_m, 20, 10000)) return "curve_radius_m must be in [20, 10000]";
  if (!in(curve_angle_deg, -90, 90)) return "curve_angle_deg must be in [-90, 90]";
  if (lanes_per_direction < 1 || lanes_per_direction > 4) return "lanes_per_direction must be 1..4";
  if (!in(lane_width_m, 2.5, 5)) return "lane_width_m must be in [2.5, 5]";
  if (!in(parking_width_m, 0, 4)) return "parking_width_m must be in [0, 4]";
  if (!in(sidewalk_width_m, 1, 10)) return "sidewalk_width_m must be in [1, 10]";
  if (!in(curb_height_m, 0.01, 0.4)) return "curb_height_m must be in [0.01, 0.4]";
  if (!in(cross_road_width_m, 6, 30)) return "cross_road_width_m must be in [6, 30]";
  if (!in(crosswalk_length_m, 1, 6)) return "crosswalk_length_m must be in [1, 6]";
  if (!in(intersection_station_m, cross_road_width_m, straight1_m - cross_road_width_m))
    return "intersection_station_m must lie on the first straight, one cross-road width from its ends";
  if (!in(dash_length_m, 0.5, 20) || !in(dash_gap_m, 0.5, 40))
    return "dash_length_m and dash_gap_m must be in [0.5, 20] and [0.5, 40]";
  if (!in(line_width_m, 0.05, 0.5)) return "line_width_m must be in [0.05, 0.5]";
  if (!in(arrow_station_m, 0, roadLength()) || !in(word_station_m, 0, roadLength()))
    return "arrow_station_m and word_station_m must lie on the road";
  if (word.empty() || word.size() > 8) return "word must have 1..8 letters";
  for (char c : word)
    if (c < 'A' || c > 'Z') return "word must be upper-case letters A-Z";
  if (!in(building_min_height_m, 3, 200) || !in(building_max_height_m, building_min_height_m, 200))
    return "building_min_height_m must be in [3, 200] and building_max_height_m >= building_min_height_m";
  if (!in(tree_spacing_m, 0, 1000) || (tree_spacing_m > 0 && tree_spacing_m < 4))
    return "tree_spacing_m must be 0 or >= 4";
  if (!in(pole_spacing_m, 0, 1000) || (pole_spacing_m > 0 && pole_spacing_m < 5))
    return "pole_spacing_m must be 0 or >= 5";
  if (!in(parked_car_probability, 0, 1)) return "parked_car_probability must be in [0, 1]";
  if (texture_px_per_m < 4 || texture_px_per_m > 100) return "texture_px_per_m must be in [4, 100]";
  return {};
}

std::string ConditionOptions::check() const {
  if (!in(wear, 0, 1)) return "wear must be in [0, 1]";
  if (!in(snow, 0, 1)) return "snow must be in [0, 1]";
  if (!in(night, 0, 1)) return "night must be in [0, 1]";
  if (!in(headlights, 0, 5)) return "headlights must be in [0, 5]";
  if (!in(street_lights, 0, 5)) return "street_lights must be in [0, 5]";
  if (!in(fog, 0, 1)) return "fog must be in [0, 1]";
  if (!in(fog_visibility_m, 1, 10000)) return "fog_visibility_m must be in [1, 10000]";
  if (!in(rain, 0, 1)) return "rain must be in [0, 1]";
  if (!in(glare, 0, 1)) return "glare must be in [0, 1]";
  if (!in(glare_x, 0, 1) || !in(glare_y, 0, 1)) return "glare_x and glare_y must be in [0, 1]";
  if (!in(noise_sigma, 0, 100)) return "noise_sigma must be in [0, 100]";
  if (jpeg_quality < 0 || jpeg_quality > 100) return "jpeg_quality must be 0 (off) or 1..100";
  if (!in(motion_blur_px, 0, 100)) return "motion_blur_px must be in [0, 100]";
  if (!in(exposure, 0.05, 4)) return "exposure must be in [0.05, 4]";
  if (!in(sun_elevation_deg, 0, 90)) return "sun_elevation_deg must be in [0, 90]";
  if (!in(sun_azimuth_deg, -360, 360)) return "sun_azimuth_deg must be in [-360, 360]";
  if (!in(warmth, -1, 1)) return "warmth must be in [-1, 1]";
  return {};
}

std::string DatabaseOptions::check() const {
  if (!in(start_m, 0, 1e5)) return "start_m must be >= 0";
  if (!(end_m < 0 || end_m > start_m)) return "end_m must be < 0 (road end) or > start_m";
  if (!in(spacing_m, 0.1, 1000)) return "spacing_m must be in [0.1, 1000]";
  if (!in(lateral_m, -30, 30)) return "lateral_m must be in [-30, 30]";
  if (!in(camera_height_m, 0.3, 10)) return "camera_height_m must be in [0.3, 10]";
  if (!in(pitch_deg, -45, 45)) return "pitch_deg must be in [-45, 45]";
  if (!in(fov_deg, 10, 150)) return "fov_deg must be in [10, 150]";
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return "width and height must be in [16, 8192]";
  if (format != "jpg" && format != "png") return "format must be jpg or png";
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in [1, 100]";
  return {};
}

std::string LiveOptions::check() const {
  if (frames < 1 || frames > 100000) return "frames must be in [1, 100000]";
  if (!in(fps, 1, 120)) return "fps must be in [1, 120]";
  if (!in(start_m, 0, 1e5)) return "start_m must be >= 0";
  if (!in(speed_mps, 0.5, 60)) return "speed_mps must be in [0.5, 60]";
  if (!in(speed_variation, 0, 0.9)) return "speed_variation must be in [0, 0.9]";
  if (!in(speed_period_s, 0.5, 1000) || !in(lateral_period_s, 0.5, 1000) || !in(heading_period_s, 0.5, 1000))
    return "speed_period_s, lateral_period_s and heading_period_s must be in [0.5, 1000]";
  if (!in(lateral_m, -30, 30) || !in(lateral_offset_m, -5, 5) || !in(lateral_wobble_m, 0, 5))
    return "lateral_m must be in [-30, 30], lateral_offset_m in [-5, 5], lateral_wobble_m in [0, 5]";
  if (!in(heading_wobble_deg, 0, 30)) return "heading_wobble_deg must be in [0, 30]";
  if (!in(pitch_deg, -45, 45) || !in(pitch_wobble_deg, 0, 10) || !in(roll_wobble_deg, 0, 10))
    return "pitch_deg must be in [-45, 45], pitch_wobble_deg and roll_wobble_deg in [0, 10]";
  if (!in(camera_height_m, 0.3, 10)) return "camera_height_m must be in [0.3, 10]";
  if (!in(fov_deg, 10, 150)) return "fov_deg must be in [10, 150]";
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return "width and height must be in [16, 8192]";
  if ((width % 2) || (height % 2)) return "width and height must be even (H.264 4:2:0)";
  if (video_crf < 0 || video_crf > 51) return "video_crf must be in [0, 51]";
  return {};
}

std::string GpsOptions::check() const {
  if (!in(rate_hz, 1, 10)) return "rate_hz must be in [1, 10]";
  if (!in(sigma_m, 0, 100)) return "sigma_m must be in [0, 100]";
  if (!in(correlation_s, 0, 1000)) return "correlation_s must be in [0, 1000]";
  if (!in(heading_sigma_deg, 0, 90)) return "heading_sigma_deg must be in [0, 90]";
  if (!in(dropout_rate, 0, 1)) return "dropout_rate must be in [0, 1] (per second)";
  if (!in(dropout_s, 0, 1000)) return "dropout_s must be in [0, 1000]";
  return {};
}

std::string ImuOptions::check() const {
  if (!in(rate_hz, 1, 1000)) return "rate_hz must be in [1, 1000]";
  if (!in(sigma_deg, 0, 10)) return "sigma_deg must be in [0, 10]";
  if (!in(bias_deg, -10, 10)) return "bias_deg must be in [-10, 10]";
  return {};
}

std::string PanoramaOptions::check() const {
  if (!in(spacing_m, 1, 1000)) return "spacing_m must be in [1, 1000]";
  if (!in(lateral_m, -30, 30)) return "lateral_m must be in [-30, 30]";
  if (!in(camera_height_m, 0.3, 10)) return "camera_height_m must be in [0.3, 10]";
  if (width < 64 || width > 16384 || width % 2) return "width must be even and in [64, 16384]";
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in [1, 100]";
  return {};
}

}  // namespace sd::sim
