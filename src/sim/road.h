#pragma once
// The street's geometry in local ENU metres: a centreline of straight, curved and straight sections, a cross
// street at one station, and the painted markings as exact functions of the road coordinates (station s
// along the centreline, offset d to the right of the travel direction). Paint is procedural, so the ray
// caster evaluates it per pixel at the exact hit point.
#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "sim/sim_options.h"

namespace sd::sim {

/// Marker classes of the truth label images (value of a label pixel).
enum Marker : std::uint8_t {
  kNoMarker = 0,
  kYellowSolid = 1,  ///< double yellow centre line
  kWhiteSolid = 2,   ///< solid white edge line
  kWhiteDashed = 3,  ///< dashed white lane divider
  kStopLine = 4,
  kCrosswalk = 5,
  kArrow = 6,
  kWord = 7,
};
const char* markerName(int marker);
inline bool markerIsYellow(int m) { return m == kYellowSolid; }

/// A longitudinal painted line of the main road (what the truth polylines trace).
struct LaneLine {
  std::string id;  ///< "yellow_left", "divider_right_1", "edge_right", ...
  double d = 0;    ///< offset of the line's centre right of the centreline
  bool yellow = false;
  bool dashed = false;
};

/// Where a ground point lies: road coordinates and which surface it is.
struct GroundInfo {
  double s = 0;           ///< station along the main road centreline
  double d = 0;           ///< offset right of the centreline
  double a = 1e9;         ///< along-road offset from the intersection centre (first straight only)
  double b = 0;           ///< offset along the cross street (right of the main road positive)
  bool road = false;      ///< asphalt at road level (else raised: sidewalk or lot)
  bool sidewalk = false;  ///< raised and within a sidewalk
};

struct PaintSample {
  int marker = kNoMarker;  ///< class of the paint at the point
  double coverage = 0;     ///< 0..1 paint coverage (fractional at the edges of the decals)
};

class RoadGeometry {
 public:
  explicit RoadGeometry(const WorldOptions& opt);

  /// ENU x/y of the point at station s, offset d (beyond the ends the straights continue).
  Eigen::Vector2d pointAt(double s, double d = 0) const;
  /// Compass heading (degrees) of the centreline at station s.
  double headingDegAt(double s) const;
  /// Road coordinates and surface of an ENU ground point.
  GroundInfo ground(double x, double y) const;
  /// Paint at a road-level ground point (kNoMarker off the road).
  PaintSample paint(const GroundInfo& g) const;
  /// The longitudinal lines, left to right.
  const std::vector<LaneLine>& laneLines() const { return lines_; }
  /// True where longitudinal lines are painted at station s (they stop at the intersection's stop lines).
  bool linesPaintedAt(double s) const;
  /// True when a dashed line has paint at station s.
  bool dashOn(double s) const;

  double length() const { return length_; }
  double halfWidth() const { return half_width_; }         ///< curb-to-curb half width
  double travelHalfWidth() const { return travel_half_; }  ///< centreline to edge line
  const WorldOptions& options() const { return opt_; }

 private:
  struct Segment {
    bool arc = false;
    double s0 = 0, len = 0;
    Eigen::Vector2d start{0, 0};       // start point
    double h0 = 0;                     // start heading (radians, compass)
    double sign = 1;                   // arcs: +1 turns right
    Eigen::Vector2d centre{0, 0};      // arcs only (initialised: straights copy it too)
    Eigen::Vector2d f{0, 1}, r{1, 0};  // unit forward and right at the start (straights: everywhere)
  };
  void roadCoords(double x, double y, double& s, double& d) const;
  double decal(const cv::Mat& mask, double s, double d, double s_c, double d_c) const;

  WorldOptions opt_;
  std::vector<Segment> seg_;
  std::vector<LaneLine> lines_;
  double length_ = 0, half_width_ = 0, travel_half_ = 0;
  double cross_half_ = 0, crosswalk0_ = 0, crosswalk1_ = 0, stop0_ = 0, stop1_ = 0;
  cv::Mat arrow_, word_;  // CV_8U decal masks, rows from far (+s) to near, columns left to right
  double arrow_half_len_ = 0, arrow_half_w_ = 0, word_half_len_ = 0, word_half_w_ = 0;
  double decal_res_m_ = 0.02;
};

}  // namespace sd::sim
