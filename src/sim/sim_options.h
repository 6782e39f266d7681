#pragma once
// Options of the synthetic street world (sections of a scenario YAML in config/scenarios/; `--set
// section.key=value` overrides one field). Every struct has defaults, visit() and check() (see
// core/config.h). The defaults make the "clear" demo scenario: a 370 m street near the paper's Minneapolis
// location.
#include <string>

namespace sd::sim {

/// Section `world`: the street, its paint and what stands beside it.
struct WorldOptions {
  double origin_lat_deg = 44.9745;       ///< latitude of the local ENU origin = start of the road centreline
  double origin_lon_deg = -93.2705;      ///< longitude of the origin
  double road_heading_deg = 218.36;      ///< compass heading of the first straight (the paper's test view)
  double straight1_m = 150;              ///< length of the first straight section
  double curve_radius_m = 120;           ///< radius of the curve between the straights
  double curve_angle_deg = 35;           ///< heading change over the curve (positive turns right)
  double straight2_m = 150;              ///< length of the second straight section
  int lanes_per_direction = 2;           ///< travel lanes each way (>= 2 gives dashed dividers)
  double lane_width_m = 3.5;             ///< width of one travel lane
  double parking_width_m = 2.5;          ///< parking strip between the edge line and the curb
  double sidewalk_width_m = 3.0;         ///< sidewalk between curb and building line
  double curb_height_m = 0.15;           ///< height of curb, sidewalk and lots above the road
  double intersection_station_m = 70;    ///< station of the cross street on the first straight
  double cross_road_width_m = 14;        ///< curb-to-curb width of the cross street
  double crosswalk_length_m = 3.0;       ///< depth of the zebra crossings along the road
  double dash_length_m = 3.0;            ///< painted part of a dashed divider (US: 10 ft)
  double dash_gap_m = 9.0;               ///< gap between dashes (US: 30 ft)
  double line_width_m = 0.15;            ///< width of white lines and of each yellow line
  double arrow_station_m = 110;          ///< station of the painted straight arrow (right inner lane)
  double word_station_m = 125;           ///< station of the painted word (right outer lane)
  std::string word = "ONLY";             ///< the painted word (A-Z)
  double building_min_height_m = 6;      ///< facade height range
  double building_max_height_m = 24;     ///< facade height range
  double tree_spacing_m = 14;            ///< mean spacing of sidewalk trees (0 = none)
  double pole_spacing_m = 30;            ///< spacing of street-light poles (0 = none)
  double parked_car_probability = 0.55;  ///< share of parking slots taken (drawn anew for every traversal)
  int texture_px_per_m = 20;             ///< facade texture resolution

  template <class V>
  void visit(V& v) {
    v("origin_lat_deg", origin_lat_deg);
    v("origin_lon_deg", origin_lon_deg);
    v("road_heading_deg", road_heading_deg);
    v("straight1_m", straight1_m);
    v("curve_radius_m", curve_radius_m);
    v("curve_angle_deg", curve_angle_deg);
    v("straight2_m", straight2_m);
    v("lanes_per_direction", lanes_per_direction);
    v("lane_width_m", lane_width_m);
    v("parking_width_m", parking_width_m);
    v("sidewalk_width_m", sidewalk_width_m);
    v("curb_height_m", curb_height_m);
    v("intersection_station_m", intersection_station_m);
    v("cross_road_width_m", cross_road_width_m);
    v("crosswalk_length_m", crosswalk_length_m);
    v("dash_length_m", dash_length_m);
    v("dash_gap_m", dash_gap_m);
    v("line_width_m", line_width_m);
    v("arrow_station_m", arrow_station_m);
    v("word_station_m", word_station_m);
    v("word", word);
    v("building_min_height_m", building_min_height_m);
    v("building_max_height_m", building_max_height_m);
    v("tree_spacing_m", tree_spacing_m);
    v("pole_spacing_m", pole_spacing_m);
    v("parked_car_probability", parked_car_probability);
    v("texture_px_per_m", texture_px_per_m);
  }
  std::string check() const;
  /// Length of the centreline (both straights and the curve).
  double roadLength() const;
};

/// Sections `conditions` (live traversal) and `db_conditions` (database and panoramas): what the camera sees
/// through. Strengths are 0 (off) .. 1 (full).
struct ConditionOptions {
  double wear = 0;                ///< worn paint: share of marker paint gone (1 = all of it)
  double snow = 0;                ///< snow cover of road and sidewalks
  double night = 0;               ///< darkness; headlights and street lights take over
  double headlights = 1.0;        ///< headlight brightness at night (relative)
  double street_lights = 1.0;     ///< street-light brightness at night (relative)
  double fog = 0;                 ///< fog density
  double fog_visibility_m = 25;   ///< meteorological visibility at fog = 1
  double rain = 0;                ///< rain: streaks, wet darker road, lower contrast
  double glare = 0;               ///< veiling glare and bloom of bright pixels
  double glare_x = 0.5;           ///< glare source in the image, fraction of the width
  double glare_y = 0.3;           ///< glare source in the image, fraction of the height
  double noise_sigma = 0;         ///< sensor noise, standard deviation in grey levels
  int jpeg_quality = 0;           ///< JPEG round trip at this quality (0 = none)
  double motion_blur_px = 0;      ///< zoom blur length at the image corners in pixels (0 = none)
  double exposure = 1.0;          ///< brightness multiplier (time of day, camera exposure)
  double sun_elevation_deg = 50;  ///< sun elevation (shading of facades, cars)
  double sun_azimuth_deg = 150;   ///< sun compass azimuth
  double warmth = 0;              ///< colour temperature shift: + warmer (evening), - cooler

  template <class V>
  void visit(V& v) {
    v("wear", wear);
    v("snow", snow);
    v("night", night);
    v("headlights", headlights);
    v("street_lights", street_lights);
    v("fog", fog);
    v("fog_visibility_m", fog_visibility_m);
    v("rain", rain);
    v("glare", glare);
    v("glare_x", glare_x);
    v("glare_y", glare_y);
    v("noise_sigma", noise_sigma);
    v("jpeg_quality", jpeg_quality);
    v("motion_blur_px", motion_blur_px);
    v("exposure", exposure);
    v("sun_elevation_deg", sun_elevation_deg);
    v("sun_azimuth_deg", sun_azimuth_deg);
    v("warmth", warmth);
  }
  std::string check() const;
};

/// Section `database`: the earlier clear drive whose frames form OUT/db/.
struct DatabaseOptions {
  double start_m = 0;            ///< first station
  double end_m = -1;             ///< last station (< 0: the road's end)
  double spacing_m = 2.0;        ///< distance between database frames
  double lateral_m = 1.75;       ///< offset right of the centreline (1.75 = centre of the right inner lane)
  double camera_height_m = 1.4;  ///< camera height above the road
  double pitch_deg = 0;          ///< camera pitch
  double fov_deg = 75;           ///< horizontal field of view
  int width = 640;               ///< image size
  int height = 480;              ///< image size
  std::string format = "jpg";    ///< "jpg" or "png"
  int jpeg_quality = 92;         ///< quality of jpg files

  template <class V>
  void visit(V& v) {
    v("start_m", start_m);
    v("end_m", end_m);
    v("spacing_m", spacing_m);
    v("lateral_m", lateral_m);
    v("camera_height_m", camera_height_m);
    v("pitch_deg", pitch_deg);
    v("fov_deg", fov_deg);
    v("width", width);
    v("height", height);
    v("format", format);
    v("jpeg_quality", jpeg_quality);
  }
  std::string check() const;
};

/// Section `live`: the degraded drive, recorded as a user's dashcam would.
struct LiveOptions {
  int frames = 300;                 ///< number of video frames
  double fps = 15;                  ///< frame rate
  double start_m = 20;              ///< station at t = 0
  double speed_mps = 8;             ///< mean speed
  double speed_variation = 0.2;     ///< relative amplitude of the speed change
  double speed_period_s = 12;       ///< period of the speed change
  double lateral_m = 1.75;          ///< mean offset right of the centreline
  double lateral_offset_m = 0.35;   ///< constant offset from the database drive's line
  double lateral_wobble_m = 0.3;    ///< amplitude of the drift within the lane
  double lateral_period_s = 9;      ///< period of the drift
  double heading_wobble_deg = 1.5;  ///< amplitude of the heading wobble on top of the road direction
  double heading_period_s = 5;      ///< period of the heading wobble
  double pitch_deg = -1.0;          ///< mean camera pitch (dashcams often look slightly down)
  double pitch_wobble_deg = 0.5;    ///< amplitude of pitch bumps
  double roll_wobble_deg = 0.5;     ///< amplitude of roll
  double camera_height_m = 1.4;     ///< camera height above the road
  double fov_deg = 75;              ///< horizontal field of view
  int width = 640;                  ///< frame size
  int height = 480;                 ///< frame size
  bool video = true;                ///< write live/video.mp4 (needs the ffmpeg command)
  int video_crf = 18;               ///< x264 quality of the video (lower = better)

  template <class V>
  void visit(V& v) {
    v("frames", frames);
    v("fps", fps);
    v("start_m", start_m);
    v("speed_mps", speed_mps);
    v("speed_variation", speed_variation);
    v("speed_period_s", speed_period_s);
    v("lateral_m", lateral_m);
    v("lateral_offset_m", lateral_offset_m);
    v("lateral_wobble_m", lateral_wobble_m);
    v("lateral_period_s", lateral_period_s);
    v("heading_wobble_deg", heading_wobble_deg);
    v("heading_period_s", heading_period_s);
    v("pitch_deg", pitch_deg);
    v("pitch_wobble_deg", pitch_wobble_deg);
    v("roll_wobble_deg", roll_wobble_deg);
    v("camera_height_m", camera_height_m);
    v("fov_deg", fov_deg);
    v("width", width);
    v("height", height);
    v("video", video);
    v("video_crf", video_crf);
  }
  std::string check() const;
};

/// Section `gps`: the GPS log of the live drive.
struct GpsOptions {
  double rate_hz = 1;            ///< fixes per second (1..10)
  double sigma_m = 3.0;          ///< position error, standard deviation per axis in metres
  double correlation_s = 10;     ///< error correlation time (0 = white noise)
  double heading_sigma_deg = 2;  ///< course error
  double dropout_rate = 0.02;    ///< chance per second that an outage starts
  double dropout_s = 3;          ///< length of one outage

  template <class V>
  void visit(V& v) {
    v("rate_hz", rate_hz);
    v("sigma_m", sigma_m);
    v("correlation_s", correlation_s);
    v("heading_sigma_deg", heading_sigma_deg);
    v("dropout_rate", dropout_rate);
    v("dropout_s", dropout_s);
  }
  std::string check() const;
};

/// Section `imu`: the pitch/roll log of the live drive.
struct ImuOptions {
  double rate_hz = 50;     ///< samples per second
  double sigma_deg = 0.3;  ///< noise on pitch and roll
  double bias_deg = 0.2;   ///< constant pitch bias

  template <class V>
  void visit(V& v) {
    v("rate_hz", rate_hz);
    v("sigma_deg", sigma_deg);
    v("bias_deg", bias_deg);
  }
  std::string check() const;
};

/// Section `panoramas`: 360 degree captures of a Street View car.
struct PanoramaOptions {
  bool enabled = true;           ///< write OUT/panoramas/
  double spacing_m = 10;         ///< distance between capture points
  double lateral_m = 1.75;       ///< capture car offset right of the centreline
  double camera_height_m = 2.5;  ///< camera height of the capture car
  int width = 2048;              ///< equirectangular width (height = width / 2)
  int jpeg_quality = 90;         ///< JPEG quality of the panoramas

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("spacing_m", spacing_m);
    v("lateral_m", lateral_m);
    v("camera_height_m", camera_height_m);
    v("width", width);
    v("jpeg_quality", jpeg_quality);
  }
  std::string check() const;
};

/// Section `truth`: what goes into OUT/truth/ besides masks and polylines.
struct TruthOptions {
  bool write_depth = false;  ///< also write 16-bit depth PNGs (centimetres, 0 = sky)
  bool write_labels = true;  ///< also write marker-class label PNGs

  template <class V>
  void visit(V& v) {
    v("write_depth", write_depth);
    v("write_labels", write_labels);
  }
  std::string check() const { return {}; }
};

}  // namespace sd::sim
