#pragma once
// `safedrive run`: the live system. A camera (/dev/videoN through V4L2, or a video file paced by its time
// stamps as a stand-in), fixes from gpsd, the pipeline in its real-time mode (runPipeline with
// RunOptions::realtime: frames the graph cannot admit are dropped, stale frames skipped), and optionally a
// recording of the raw stream in the replay formats:
//   DIR/video.mp4         the frames as captured (undistorted when a calibration is configured)
//   DIR/frame_times.csv   frame_index,pts_time_s (seconds since the run started, on the steady clock)
//   DIR/poses.csv         the fixes in the generic pose CSV, their times on the same clock as the frames
//                         (gpsd's UTC fix times mapped by the shortest delivery delay, GpsdClockMap)
//   DIR/gpsd.jsonl        every TPV report as gpsd sent it (a gpsd JSON log, UTC times)
// so that `safedrive replay --video DIR/video.mp4 --frames-csv DIR/frame_times.csv --poses DIR/poses.csv`
// replays any live drive, and `safedrive db` can build a store from it.
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "pipeline/pipeline.h"

namespace sd {

struct RunArgs {
  std::string camera = "/dev/video0";  ///< a V4L2 device node, or a video file
  std::string frames_csv;              ///< a video file's frame times (frame_index,pts_time_s)
  std::string gps;                     ///< gpsd://HOST:PORT; empty: no GPS
  std::string imu;                     ///< IMU log CSV (t_s,pitch_deg,roll_deg on the frames' clock)
  std::string db_dir, out = "safedrive-run", record, trace, config;
  std::vector<std::string> sets;
  int width = 1280, height = 720;  ///< camera: wanted size
  double fps = 30;                 ///< camera: wanted rate
  std::string camera_format = "auto";
  double fov_deg = 0;
  double gps_wait_s = 0;  ///< wait up to this long for a first fix before starting (0: start at once)
  bool display = false;
  bool progress = true;
};

struct LiveRunSummary {
  RunSummary run;
  std::int64_t fixes = 0, no_fix = 0, gps_connects = 0, frames_recorded = 0, poses_recorded = 0;
  int camera_reconnects = 0;
};

/// Runs the live system until the camera ends (a file) or fails, or SIGINT/SIGTERM. Throws naming the
/// device or file at fault when an input cannot be opened.
LiveRunSummary runLive(const RunArgs& a);

/// `safedrive run`.
void addRunCommand(CLI::App& app);

}  // namespace sd
