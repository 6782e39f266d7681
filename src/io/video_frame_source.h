#pragma once
// Frames of a video file decoded with cv::VideoCapture (FFMPEG backend).
//
// Time stamps: with a frame times CSV (`frame_index,pts_time_s`, as ../shared/data/*.frame_times.csv, written
// by ffprobe), t_media_ns is the CSV's pts_time_s of each frame; without one it is the container's time stamp
// of the decoded frame (CAP_PROP_POS_MSEC); where that does not increase (OpenCV reports 0 for the frames
// flushed out of the decoder at the end of a file with B-frames) the time continues at the nominal frame rate
// and estimatedTimestamps() counts it. A CSV whose row count disagrees with the video's frame count is an
// error naming the file and both counts: at opening against the container's count, and again when the decoder
// runs out of frames early or has frames left over.
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "io/frame_source.h"

namespace sd {

/// Reads a frame times CSV (`frame_index,pts_time_s`): frame_index must run 0, 1, 2, ... and the times must
/// strictly increase. Returns the times in seconds. Throws CsvError naming file:line:column.
std::vector<double> readFrameTimesCsv(const std::string& path);

class VideoFrameSource : public FrameSource {
 public:
  /// Opens the video (and reads the frame times CSV when the path is not empty). Throws std::runtime_error
  /// (CsvError for the CSV) naming the file at fault.
  explicit VideoFrameSource(const std::string& video_path, const std::string& frame_times_csv = "");

  FrameRead read() override;
  std::optional<std::int64_t> frameCount() const override;
  /// From the frame times CSV when given, else the container's rate (nullopt when it gives none).
  std::optional<double> frameRate() const override;
  std::string describe() const override;

  double fps() const { return fps_; }
  cv::Size size() const { return size_; }
  /// The frame times CSV's times in seconds (empty: the container's time stamps are used).
  const std::vector<double>& timesS() const { return times_s_; }
  const std::string& path() const { return path_; }
  /// Frames whose container time stamp did not increase and was continued at the nominal rate.
  int estimatedTimestamps() const { return estimated_; }

 private:
  FrameRead failOnce(std::string why);

  std::string path_;
  std::string times_path_;
  cv::VideoCapture cap_;
  std::vector<double> times_s_;  // from the CSV, empty when the container's time stamps are used
  std::int64_t container_count_ = 0;
  double fps_ = 0;
  cv::Size size_;
  std::uint64_t seq_ = 0;
  Nanos last_media_ns_ = 0;
  int estimated_ = 0;
  bool done_ = false;
  FrameRead final_;  // the status repeated once the stream has ended or failed
};

}  // namespace sd
