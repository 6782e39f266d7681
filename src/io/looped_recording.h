#pragma once
// A recording played several times end to end as one longer drive, for soak runs (tools/soak.sh: half an
// hour of real-time replay from a drive of a few seconds, in one process, so that memory and latency can be
// compared between its first and last minutes). Pass k's frames and pose/IMU samples are pass 0's shifted by
// k * period_s, with period_s the recording's length plus one frame interval, so that time runs on without
// a pause or a repeat; sequence ids run on too. At each wrap the vehicle jumps back to the drive's start
// (as after a GPS jump): the pipeline relocalizes there.
#include <functional>
#include <memory>

#include "io/frame_source.h"
#include "io/pose_log.h"

namespace sd {

class LoopedFrameSource : public FrameSource {
 public:
  /// open: opens the recording (called once per pass; throws as the source's constructor does). passes >= 1.
  /// period_s > 0. Throws std::invalid_argument on bad arguments.
  LoopedFrameSource(std::function<std::unique_ptr<FrameSource>()> open, int passes, double period_s);
  FrameRead read() override;
  std::optional<std::int64_t> frameCount() const override;
  std::optional<double> frameRate() const override { return inner_->frameRate(); }
  std::string describe() const override;

 private:
  std::function<std::unique_ptr<FrameSource>()> open_;
  std::unique_ptr<FrameSource> inner_;
  int passes_, pass_ = 0;
  double period_s_;
  std::uint64_t seq_ = 0;
};

/// The period of a recording whose frames are stamped first_s .. last_s at rate_fps: last - first + 1/rate.
double loopPeriodS(double first_s, double last_s, double rate_fps);

/// The samples of `passes` passes: pass 0 keeps those before first_s + period_s (and those before first_s);
/// pass k >= 1 those in [first_s, first_s + period_s) shifted by k * period_s; the last pass also keeps those
/// after the recording. Times stay increasing.
PoseLog loopPoseLog(const PoseLog& log, int passes, double first_s, double period_s);
ImuLog loopImuLog(const ImuLog& log, int passes, double first_s, double period_s);

}  // namespace sd
