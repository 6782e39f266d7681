#pragma once
// A run's outputs: frames.jsonl (a line per frame, flushed as written), overlay.mp4, masks/NNNNNN.png (the
// lane pixels drawn, for `safedrive eval`), summary.json; and with `--display`, the window (DisplaySink).
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "io/jsonl_writer.h"
#include "io/video_writer.h"
#include "pipeline/pipeline.h"

namespace sd {

class RunSinks {
 public:
  /// Creates out_dir; throws naming the folder or file that cannot be written.
  RunSinks(const std::string& out_dir, double fps, bool write_masks);
  /// A rendered frame. Never throws; a write error is kept and reported by error().
  void writeFrame(const FrameJob& job);
  /// A frame read but not processed (dropped before rendering).
  void writeDropped(const Frame& frame, DropReason reason);
  /// A frame on which a stage threw (job.failed_stage, job.failure): the run ends with that error.
  void writeFailed(const FrameJob& job);
  void close();
  /// Every rendered frame is also offered to the window (which never blocks the caller); null: none.
  void setDisplay(DisplaySink* display) { display_ = display; }
  const std::string& error() const { return error_; }
  std::int64_t linesWritten() const { return jsonl_.lines(); }

  /// The JSON line of a frame (also used by tests).
  static nlohmann::json frameJson(const FrameJob& job, const std::string& mask_rel);

 private:
  std::string dir_;
  double fps_;
  bool write_masks_;
  JsonlWriter jsonl_;
  std::unique_ptr<VideoWriter> video_;
  DisplaySink* display_ = nullptr;
  std::string error_;
};

}  // namespace sd
