#include "io/looped_recording.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/time.h"

namespace sd {

LoopedFrameSource::LoopedFrameSource(std::function<std::unique_ptr<FrameSource>()> open, int passes,
                                     double period_s)
    : open_(std::move(open)), passes_(passes), period_s_(period_s) {
  if (!open_) throw std::invalid_argument("looped recording: no way to open the recording");
  if (passes_ < 1)
    throw std::invalid_argument("looped recording: passes must be >= 1, got " + std::to_string(passes));
  if (!(period_s_ > 0) || !std::isfinite(period_s_))
    throw std::invalid_argument("looped recording: the period must be > 0 s");
  inner_ = open_();
  if (!inner_) throw std::invalid_argument("looped recording: the recording did not open");
}

FrameRead LoopedFrameSource::read() {
  FrameRead r = inner_->read();
  while (r.status == FrameStatus::kEnd && pass_ + 1 < passes_) {
    try {
      std::unique_ptr<FrameSource> next = open_();
      if (!next)
        return FrameRead::fail("looped recording: pass " + std::to_string(pass_ + 2) + " did not open");
      inner_ = std::move(next);
    } catch (const std::exception& e) {
      return FrameRead::fail("looped recording: pass " + std::to_string(pass_ + 2) + ": " + e.what());
    }
    ++pass_;
    r = inner_->read();
  }
  if (r.status != FrameStatus::kFrame) return r;
  auto f = std::make_shared<Frame>(*r.frame);  // the pixels are shared, not copied
  f->seq = seq_++;
  f->t_media_ns += sToNs(pass_ * period_s_);
  return FrameRead::ok(std::move(f));
}

std::optional<std::int64_t> LoopedFrameSource::frameCount() const {
  const auto n = inner_->frameCount();
  if (!n) return std::nullopt;
  return *n * passes_;
}

std::string LoopedFrameSource::describe() const {
  return inner_->describe() + ", played " + std::to_string(passes_) + " times";
}

double loopPeriodS(double first_s, double last_s, double rate_fps) {
  return last_s - first_s + (rate_fps > 0 ? 1.0 / rate_fps : 0.0);
}

namespace {
template <class Sample>
std::vector<Sample> loopSamples(const std::vector<Sample>& in, int passes, double first_s, double period_s) {
  std::vector<Sample> out;
  const double end_s = first_s + period_s;
  for (int k = 0; k < passes; ++k) {
    const bool first = k == 0, last = k + 1 == passes;
    for (const Sample& s : in) {
      if (s.t_s < first_s && !first) continue;
      if (s.t_s >= end_s && !last) continue;
      Sample c = s;
      c.t_s += k * period_s;
      out.push_back(c);
    }
  }
  return out;
}
}  // namespace

PoseLog loopPoseLog(const PoseLog& log, int passes, double first_s, double period_s) {
  PoseLog out;
  out.source = log.source;
  out.samples = loopSamples(log.samples, passes, first_s, period_s);
  return out;
}

ImuLog loopImuLog(const ImuLog& log, int passes, double first_s, double period_s) {
  ImuLog out;
  out.source = log.source;
  out.samples = loopSamples(log.samples, passes, first_s, period_s);
  return out;
}

}  // namespace sd
