#pragma once
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "pipeline/pipeline.h"

namespace sd {

struct ReplayArgs {
  std::string video, frames_csv, poses, imu, db_dir, out, trace, config;
  std::string poses_format = "auto";  ///< a name of sd::poseFormats(), or "auto" (detected from the content)
  std::string pose_mode;              ///< "causal" | "smooth"; empty: the config's pose.mode
  std::string pose_bad_lines = "stop";  ///< "stop" | "skip" (skipped lines counted and reported)
  std::vector<std::string> sets;
  double fov_deg = 0;
  bool realtime = false;
  bool sequential = false;  ///< the sequential runner instead of the flow graph (lossless only)
  bool display = false;     ///< the rendered frames in a window too (pipeline/display_sink.h)
  bool progress = true;
  int loop = 1;  ///< the recording played this many times end to end, as one longer drive (soak runs)
};

/// Runs a recorded drive through the pipeline and writes frames.jsonl, overlay.mp4, masks/, summary.json
/// (and the trace). Prints the end-of-run table. Throws naming the file at fault on bad inputs.
RunSummary runReplay(const ReplayArgs& a);

/// `safedrive replay`.
void addReplayCommand(CLI::App& app);

}  // namespace sd
