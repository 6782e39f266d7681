#pragma once
// Frames from a folder of images (JPEG, PNG, ...) with a time stamps CSV, for stills loggers and for tests.
//
// Two CSV layouts are accepted (the one with a `file` column wins when both could apply):
//  - `file,t_s`: one row per frame in playback order; `file` is relative to the folder (or absolute), t_s is
//  the
//    frame's time in seconds on the pose log's clock. Explicit, independent of file naming: the recommended
//    one.
//  - `frame_index,pts_time_s` (formats.md "frame times"): the folder's image files sorted by name are frames
//    0, 1, 2, ...; their number must equal the CSV's row count. Fits `ffmpeg -i clip.mp4 dir/%06d.png`
//    together with the clip's frame times CSV.
// In both, times must strictly increase. Opening checks that every image file exists (reading one is left to
// read(), which reports an undecodable file as a kError naming it).
#include <string>
#include <vector>

#include "io/frame_source.h"

namespace sd {

class ImageFolderSource : public FrameSource {
 public:
  /// Throws std::runtime_error (CsvError for the CSV) naming the folder, CSV or image file at fault.
  ImageFolderSource(const std::string& folder, const std::string& times_csv);

  FrameRead read() override;
  std::optional<std::int64_t> frameCount() const override { return static_cast<std::int64_t>(files_.size()); }
  std::optional<double> frameRate() const override { return frameRateFromTimes(times_s_); }
  std::string describe() const override;

  const std::vector<std::string>& files() const { return files_; }
  const std::vector<double>& timesS() const { return times_s_; }

 private:
  std::string folder_;
  std::string times_path_;
  std::vector<std::string> files_;  // full paths, in playback order
  std::vector<double> times_s_;
  std::size_t next_ = 0;
  bool failed_ = false;
  std::string error_;
};

}  // namespace sd
