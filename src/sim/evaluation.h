#pragma once
// `safedrive eval`: scores a run folder (frames.jsonl + lane-mask PNGs, /work/notes/formats.md) against the
// truth of a synth output folder: lane-pixel precision, recall and F1 at 3 and 5 px, the mean distance from
// the truth polylines to the nearest projected lane pixel, the chosen candidate's position and heading
// error; the same lane metrics for a baseline detector run on the live frame alone, and the GPS error as
// the pose baseline. Writes metrics.json, f1_per_frame.png and contact_sheet.png.
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "sim/truth.h"

namespace sd::sim {

struct RunCandidate {
  double lat_deg = 0, lon_deg = 0, heading_deg = 0, pitch_deg = 0;
  std::string file;
};

struct RunFrame {
  int frame = 0;
  double t_s = 0;
  std::string lane_mask;  ///< path relative to the run folder; empty when null
  std::optional<RunCandidate> candidate;
  std::string source;  ///< "relocalized" | "propagated" | "none"
};

/// Reads DIR/frames.jsonl. Throws naming the file and line at fault.
std::vector<RunFrame> readRunFrames(const std::string& run_dir);

/// Lane-marker mask (CV_8U, non-zero = paint) of a live frame by the baseline detector.
using BaselineDetector = std::function<cv::Mat(const cv::Mat& bgr)>;

struct EvalOptions {
  int contact_frames = 4;  ///< rows of the contact sheet

  template <class V>
  void visit(V& v) {
    v("contact_frames", contact_frames);
  }
  std::string check() const {
    return contact_frames < 1 || contact_frames > 32 ? "contact_frames must be 1..32" : "";
  }
};

/// Scores the run and writes the outputs into out_dir. Returns the metrics JSON (as written).
nlohmann::json evaluateRun(const TruthSet& truth, const std::string& run_dir,
                           const BaselineDetector& baseline, const std::string& out_dir,
                           const EvalOptions& opt = {});

/// One line per GPS outage of metrics["summary"]["gps_gaps"] ("GPS gap 13.000-17.000 s: F1@3px 0.812 over its
/// 59 frames, 0.845 over the 90 around it; live frame alone 0.000 / 0.000"), each starting with `indent`.
std::string gpsGapsText(const nlohmann::json& summary, const std::string& indent);

/// A line plot of per-frame values (NaN = gap) with a legend, as a BGR image.
cv::Mat plotSeries(const std::vector<std::vector<double>>& series, const std::vector<std::string>& names,
                   const std::vector<cv::Scalar>& colours, const std::string& title,
                   const std::string& y_label);

}  // namespace sd::sim
