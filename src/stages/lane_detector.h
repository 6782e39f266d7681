#pragma once
// Lane-marker detection on a clear image (paper, section "Lane Marker Detection"): BGR thresholds for white
// and yellow paint inside a road region, a Gaussian blur, Canny outlines; then lane polylines fitted to them.
// Beyond the paper (off in config/paper.yaml): paint must stand out of the road within a window that scales
// with the distance (row), and the paint that is not a lane line is classified (stop line, crosswalk, arrow,
// word), drawn in marker_mask and reported, but never made into a lane polyline.
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

/// The defaults are the detector before issue 7 (horizontal top-hat of one width, no marking classes);
/// config/default.yaml switches on the row-scaled top-hat and the marking classes.
struct LaneDetectorOptions {
  double roi_top_fraction = 0.5;  ///< road region starts at this fraction of the height (paper: bottom half)
  double roi_bottom_fraction = 1.0;  ///< and ends here (below: the car's own hood, not road; paper: 1)
  /// A frame whose mean grey level is below this is scaled linearly so that its mean is dark_target_mean
  /// before detection (the exposure a camera's gain would have given: the paint thresholds are absolute).
  /// 0 = off (paper).
  double dark_mean = 0;
  double dark_target_mean = 100;                ///< the mean grey level a dark frame is scaled to
  std::array<int, 3> white_lo{180, 180, 190};   ///< BGR lower bound of white paint (paper)
  std::array<int, 3> white_hi{255, 255, 255};   ///< BGR upper bound of white paint
  std::array<int, 3> yellow_lo{0, 150, 170};    ///< BGR lower bound of yellow paint (paper)
  std::array<int, 3> yellow_hi{150, 255, 255};  ///< BGR upper bound of yellow paint
  /// Yellow paint is saturated: (min(G, R) - B) / min(G, R) at least this (0 = off, as in the paper). Beige
  /// concrete and dry grass fall inside the paper's yellow range at about 0.15.
  double yellow_min_chroma = 0;
  int blur_ksize = 3;       ///< Gaussian blur before Canny (odd; 1 = none; paper: 3)
  double blur_sigma = 2.0;  ///< sigma of that blur (0 = derived from blur_ksize; original code: 2)
  double canny_low = 50;    ///< Canny lower hysteresis threshold (paper: 50)
  double canny_high = 150;  ///< Canny upper hysteresis threshold (paper: 400, on the mask)
  /// What Canny runs on. "mask": each blurred colour mask, as the original code did, so every colour blob has
  /// an outline. "gray": the blurred grey image (and min(G, R) - B for yellow), so only paint with a sharp
  /// boundary against the road has outlines.
  std::string canny_input = "gray";
  double tophat_width = 0.06;  ///< paint must be brighter than the road around it within a window of
                               ///< this share of the image width (top-hat; 0 = off, as in the paper); with
                               ///< tophat_per_row, the window at the bottom row of the road region
  /// The top-hat window shrinks in proportion to the distance of the row below the horizon (far paint is
  /// thin, near paint wide: one fixed width misses far paint in texture or cuts near wide paint). False: one
  /// width for every row (the original top-hat).
  bool tophat_per_row = false;
  /// The top-hat window is a square (as high as it is wide), so that paint thinner than it in any direction
  /// stands out: lines at any slant, stop lines. False: a horizontal window only.
  bool tophat_square = false;
  int tophat_min_px = 5;  ///< smallest top-hat window (rows next to the horizon), with tophat_per_row
  /// Row of the horizon as a share of the image height: paint widths shrink to zero there (row scaling).
  double horizon_fraction = 0.5;
  /// Width of a lane line at the bottom row of the road region, as a share of the image width; it scales with
  /// the row like the top-hat window. Blob widths are judged relative to it (classify_markings).
  double line_width = 0.03;
  /// Classify the paint that is not a lane line (stop lines, crosswalks, arrows, words): drawn in
  /// marker_mask and class_mask, reported in `markings`, never joined to a lane. False: the original blob
  /// filters (elongation, angle, width) decide alone what is lane paint, and the rest is dropped.
  bool classify_markings = false;
  double max_line_width_ratio = 4.0;  ///< lane pieces are at most this many line widths wide (a double line
                                      ///< merged in one blob is about 3), with classify_markings
  int min_crosswalk_bars = 3;         ///< side-by-side bars of a crosswalk (or letters of a word), at least
  /// On a dark frame (night: its mean grey level below dark_mean), a stop line or an arrow whose outline is
  /// this much longer than its length x width rectangle's (boundary pixels over that perimeter) is not paint
  /// (with classify_markings): the snow patches and slush the headlights light pass for stop lines and arrows
  /// by their shape, and are ragged (1.2-2.2), painted bars straight (0.9-1.07). Day frames keep every
  /// marking: real ones can be ragged too (arrows 1.2, a far word merged into one blob 1.4-1.7), and in
  /// daylight snow is not lit into bright patches. 0: off.
  double marking_max_ragged = 0;
  /// Small paint blobs (far dashes, which are dots near the horizon) join a lane line they lie on.
  bool attach_far_paint = false;
  /// A line shorter than min_lane_span (one dash of a dashed line) is a lane line when it runs towards the
  /// long lines' vanishing point (with classify_markings).
  bool short_lines = false;
  /// Far lines beyond an intersection, or far dashes no lane line reaches, are chains of dots a few pixels
  /// each (a thin line seen at a grazing angle breaks into one-row steps): dots that lie on one straight line
  /// running to the lines' vanishing point, each no wider than the paint width at its row, make a lane line
  /// of their own (with classify_markings; drawn only where its dots are).
  bool far_chains = false;
  int far_chain_min_dots = 4;  ///< blobs a chain holds at least (each on its own rows)
  /// No far chain beyond the outermost long line on its side when that line is solid or a single yellow line
  /// (the road's edge: beyond it a barrier's top edge, rails and the other carriageway run to the vanishing
  /// point too; yellow lies left of the traffic, double where lanes lie beyond it).
  bool far_chain_solid_edges = false;
  double dashed_max_coverage = 0.8;  ///< a lane whose paint covers less of its rows than this is dashed
  double min_contrast = 20;          ///< by at least this much: grey level for white, min(R,G)-B for yellow
  /// Thin paint far away is blurred below white_lo (solidWhiteRight's outer dashes peak at 170-186 on a road
  /// at 95): it is white paint too when every channel is at least this and it stands out of the road by
  /// strong_contrast in grey level (with tophat_per_row; 0 = off, as in the paper).
  int white_strong_lo = 0;
  double strong_contrast = 50;  ///< the grey-level contrast that tier needs
  /// ... within a square top-hat window of this many lane-line widths at its row: thin paint, not a patch of
  /// bright concrete or a barrier's face, which the wide window of tophat_width lets through
  double strong_window_lines = 3;
  /// ... and neutral or bluish white (red at most this above blue): sunlit concrete and barriers are warm
  double strong_max_warmth = 10;
  /// A far chain mostly of such paint holds two dots at least this many lane-line widths (at their row) long
  /// along it: dashes, not specks of gravel or grass along a verge
  double faint_chain_dash_lw = 2.5;
  int support_radius_px = 2;  ///< a blob boundary pixel counts as outlined within this distance of an edge
  double min_edge_support = 0.4;   ///< keep a blob when this share of its boundary is outlined (0 = keep all)
  int min_component_px = 20;       ///< paint blobs smaller than this are noise (0 = keep all)
  double max_marker_width = 0.06;  ///< blobs wider (across their main axis) than this share of the image
                                   ///< width are not paint: cars, bright concrete (0 = no limit)
  double min_elongation = 2.0;     ///< blobs need length / width >= this (0 = no limit): paint is long
  double max_lane_angle_deg = 75;  ///< blobs further than this from vertical are not lane paint (cars, rails;
                                   ///< a camera in its lane sees the edge lines at 75-81 deg: 80 in
                                   ///< config/default.yaml)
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
    v("dark_mean", dark_mean);
    v("dark_target_mean", dark_target_mean);
    v("white_lo", white_lo);
    v("white_hi", white_hi);
    v("yellow_lo", yellow_lo);
    v("yellow_hi", yellow_hi);
    v("yellow_min_chroma", yellow_min_chroma);
    v("blur_ksize", blur_ksize);
    v("blur_sigma", blur_sigma);
    v("canny_low", canny_low);
    v("canny_high", canny_high);
    v("canny_input", canny_input);
    v("tophat_width", tophat_width);
    v("tophat_per_row", tophat_per_row);
    v("tophat_square", tophat_square);
    v("tophat_min_px", tophat_min_px);
    v("horizon_fraction", horizon_fraction);
    v("line_width", line_width);
    v("classify_markings", classify_markings);
    v("max_line_width_ratio", max_line_width_ratio);
    v("min_crosswalk_bars", min_crosswalk_bars);
    v("marking_max_ragged", marking_max_ragged);
    v("attach_far_paint", attach_far_paint);
    v("short_lines", short_lines);
    v("far_chains", far_chains);
    v("far_chain_min_dots", far_chain_min_dots);
    v("far_chain_solid_edges", far_chain_solid_edges);
    v("dashed_max_coverage", dashed_max_coverage);
    v("min_contrast", min_contrast);
    v("white_strong_lo", white_strong_lo);
    v("strong_contrast", strong_contrast);
    v("strong_window_lines", strong_window_lines);
    v("strong_max_warmth", strong_max_warmth);
    v("faint_chain_dash_lw", faint_chain_dash_lw);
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
  std::string style = "solid";      ///< "solid" or "dashed" (paint covers few of the rows it spans)
  /// Extended down to the bottom row of the road region (extend_to_bottom). False: a line drawn only where
  /// its paint is (a short line alone, or a far chain: beyond an intersection the line may not go on).
  bool extended = true;
};

/// Class of a paint pixel (LaneDetection::class_mask) and of a reported marking.
enum class MarkingClass : std::uint8_t {
  kNone = 0,
  kLaneLine = 1,   ///< paint of a lane line (a `lanes` polyline)
  kStopLine = 2,   ///< transverse line across the lane (also the lines of a crossing street)
  kCrosswalk = 3,  ///< bars side by side
  kArrow = 4,      ///< a single symbol with a head wider than its shaft
  kWord = 5,       ///< letters side by side
  kOther = 6,      ///< paint that is none of the above (paper settings: every blob not on a lane)
};
/// "lane_line", "stop_line", "crosswalk", "arrow", "word", "other" ("none" for kNone).
const char* markingClassName(MarkingClass c);

/// A painted marking that is not a lane line.
struct RoadMarking {
  MarkingClass cls = MarkingClass::kOther;
  std::string color;               ///< "white" or "yellow"
  cv::Rect box;                    ///< bounding box, image pixels
  std::vector<cv::Point> contour;  ///< outline (convex hull of its paint), image pixels
  long area_px = 0;                ///< paint pixels
};

struct LaneDetection {
  cv::Mat marker_mask;                ///< CV_8U, 255 on marker paint (filled: lanes and markings), image size
  cv::Mat edge_mask;                  ///< CV_8U, 255 on the Canny outlines of the markers
  cv::Mat class_mask;                 ///< CV_8U, MarkingClass of each marker_mask pixel (0 elsewhere)
  std::vector<LanePolyline> lanes;    ///< fitted lane polylines (lane lines only)
  std::vector<RoadMarking> markings;  ///< the other markings (empty unless classify_markings)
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
