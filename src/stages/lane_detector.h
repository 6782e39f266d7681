#pragma once
// Lane-marker detection on a clear image (paper, section "Lane Marker Detection"): BGR thresholds for white
// and yellow paint inside a road region, a Gaussian blur, Canny outlines; then lane polylines fitted to them.
#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct LaneDetectorOptions {
  double roi_top_fraction = 0.5;  ///< road region starts at this fraction of the height (paper: bottom half)
  double roi_bottom_fraction = 1.0;  ///< and ends here (below: the car's own hood, not road; paper: 1)
  std::array<int, 3> white_lo{180, 180, 190};   ///< BGR lower bound of white paint (paper)
  std::array<int, 3> white_hi{255, 255, 255};   ///< BGR upper bound of white paint
  std::array<int, 3> yellow_lo{0, 150, 170};    ///< BGR lower bound of yellow paint (paper)
  std::array<int, 3> yellow_hi{150, 255, 255};  ///< BGR upper bound of yellow paint
  int blur_ksize = 3;                           ///< Gaussian blur before Canny (odd; 1 = none; paper: 3)
  double blur_sigma = 2.0;  ///< sigma of that blur (0 = derived from blur_ksize; original code: 2)
  double canny_low = 50;    ///< Canny lower hysteresis threshold (paper: 50)
  double canny_high = 150;  ///< Canny upper hysteresis threshold (paper: 400, on the mask)
  /// What Canny runs on. "mask": each blurred colour mask, as the original code did, so every colour blob has
  /// an outline. "gray": the blurred grey image (and min(G, R) - B for yellow), so only paint with a sharp
  /// boundary against the road has outlines.
  std::string canny_input = "gray";
  double tophat_width = 0.06;  ///< paint must be brighter than the road around it within a window of
                               ///< this share of the image width (top-hat; 0 = off, as in the paper)
  double min_contrast = 20;    ///< by at least this much: grey level for white, min(R,G)-B for yellow
  int support_radius_px = 2;   ///< a blob boundary pixel counts as outlined within this distance of an edge
  double min_edge_support = 0.4;   ///< keep a blob when this share of its boundary is outlined (0 = keep all)
  int min_component_px = 20;       ///< paint blobs smaller than this are noise (0 = keep all)
  double max_marker_width = 0.06;  ///< blobs wider (across their main axis) than this share of the image
                                   ///< width are not paint: cars, bright concrete (0 = no limit)
  double min_elongation = 2.0;     ///< blobs need length / width >= this (0 = no limit): paint is long
  double max_lane_angle_deg = 75;  ///< blobs further than this from vertical are not lane paint (cars, rails)
  double join_tolerance = 0.04;    ///< a blob joins a lane when within this share of the image width at
                                   ///< the bottom row (shrinking towards the top of the road region)
  double join_angle_deg = 15;      ///< and when its direction is within this many degrees of the lane's
  int poly_degree = 2;             ///< degree of x = f(y) per lane (1 or 2)
  double min_lane_span = 0.15;     ///< lanes must cover this share of the road-region height
  double min_lane_area = 0.0002;   ///< and hold this share of the image area in paint
  int max_lane_blobs = 100;        ///< only the blobs covering the most rows are grouped (bounds the time)
  int max_lanes = 6;               ///< most polylines kept (the ones with the most paint)
  bool mask_lanes_only = true;     ///< marker_mask keeps only paint on a kept lane (false: every paint blob)
  bool extend_to_bottom = true;    ///< extend each polyline down to the bottom row of the road region
  int polyline_step_px = 10;       ///< vertical spacing of polyline vertices

  template <class V>
  void visit(V& v) {
    v("roi_top_fraction", roi_top_fraction);
    v("roi_bottom_fraction", roi_bottom_fraction);
    v("white_lo", white_lo);
    v("white_hi", white_hi);
    v("yellow_lo", yellow_lo);
    v("yellow_hi", yellow_hi);
    v("blur_ksize", blur_ksize);
    v("blur_sigma", blur_sigma);
    v("canny_low", canny_low);
    v("canny_high", canny_high);
    v("canny_input", canny_input);
    v("tophat_width", tophat_width);
    v("min_contrast", min_contrast);
    v("support_radius_px", support_radius_px);
    v("min_edge_support", min_edge_support);
    v("min_component_px", min_component_px);
    v("max_marker_width", max_marker_width);
    v("min_elongation", min_elongation);
    v("max_lane_angle_deg", max_lane_angle_deg);
    v("join_tolerance", join_tolerance);
    v("join_angle_deg", join_angle_deg);
    v("poly_degree", poly_degree);
    v("min_lane_span", min_lane_span);
    v("min_lane_area", min_lane_area);
    v("max_lane_blobs", max_lane_blobs);
    v("max_lanes", max_lanes);
    v("mask_lanes_only", mask_lanes_only);
    v("extend_to_bottom", extend_to_bottom);
    v("polyline_step_px", polyline_step_px);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

struct LanePolyline {
  std::vector<cv::Point2f> points;  ///< image pixels, ordered from the bottom of the image upwards
  std::string color;                ///< "white" or "yellow"
};

struct LaneDetection {
  cv::Mat marker_mask;              ///< CV_8U, 255 on lane-marker paint (filled), image size
  cv::Mat edge_mask;                ///< CV_8U, 255 on the Canny outlines of the markers
  std::vector<LanePolyline> lanes;  ///< fitted lane polylines
};

class LaneDetector {
 public:
  explicit LaneDetector(LaneDetectorOptions options);
  /// Never throws; an empty image gives an empty detection.
  LaneDetection detect(const cv::Mat& bgr) const;
  const LaneDetectorOptions& options() const { return opt_; }

 private:
  LaneDetectorOptions opt_;
};

}  // namespace sd
