#pragma once
// Where live frames come from (a video file, a folder of images, later a camera), behind one interface so the
// capture node and the sequential runner do not care.
//
// Every source numbers its frames 0, 1, 2, ... without gaps (Frame::seq), stamps t_capture_ns with the steady
// clock when the frame was read and t_media_ns with the source's own time stamp (frame times CSV, PTS), and
// hands out BGR 8-bit images. Opening a source (the constructor) throws with a message naming the file at
// fault; reading (next()) never throws.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/frame.h"

namespace sd {

enum class FrameStatus {
  kFrame,  ///< `frame` holds the next frame
  kEnd,    ///< the stream ended normally
  kError,  ///< the stream cannot go on; `error` says why (naming the file)
};

struct FrameRead {
  FrameStatus status = FrameStatus::kEnd;
  FramePtr frame;     ///< set when status == kFrame
  std::string error;  ///< set when status == kError

  static FrameRead ok(FramePtr f) { return {FrameStatus::kFrame, std::move(f), {}}; }
  static FrameRead end() { return {FrameStatus::kEnd, nullptr, {}}; }
  static FrameRead fail(std::string why) { return {FrameStatus::kError, nullptr, std::move(why)}; }
};

/// The frame rate that time stamps in seconds imply: one over their median interval (nullopt with fewer
/// than two, or intervals that are not positive).
std::optional<double> frameRateFromTimes(const std::vector<double>& times_s);

class FrameSource {
 public:
  virtual ~FrameSource() = default;

  /// The next frame, the end of the stream, or an error. After kEnd or kError every call returns the same
  /// status again. Never throws.
  virtual FrameRead read() = 0;

  /// Convenience over read(): the next frame, or nullopt at the end of the stream and on an error
  /// (lastError() tells them apart).
  std::optional<FramePtr> next() {
    FrameRead r = read();
    if (r.status == FrameStatus::kFrame) return std::move(r.frame);
    last_error_ = r.error;
    return std::nullopt;
  }
  /// Why next() returned nullopt, empty for a normal end of stream.
  const std::string& lastError() const { return last_error_; }

  /// Number of frames the source will produce, when known in advance.
  virtual std::optional<std::int64_t> frameCount() const = 0;
  /// Frames per second, when known: a video's frame times (their median interval) or its container's rate,
  /// a camera's negotiated rate. The overlay video is written at it (25 when unknown).
  virtual std::optional<double> frameRate() const { return std::nullopt; }
  /// Short description for logs ("video clip.mp4 (221 frames, 960x540, times from clip.frame_times.csv)").
  virtual std::string describe() const = 0;

 private:
  std::string last_error_;
};

}  // namespace sd
