#pragma once
// Real-time replay of a recording: each frame is handed over as a camera would deliver it. The first frame
// is taken when its read begins; frame k is taken its media time stamp's distance after it, and handed over
// once taken and decoded (its decode time after that). A frame's age starts when it was taken, so that
// decoding and any lag of the reader count in its latency and age checks.
#include "core/time.h"

namespace sd {

class ReplayPacer {
 public:
  struct Times {
    Nanos taken = 0;  ///< steady-clock time the frame was taken (its capture time)
    Nanos due = 0;    ///< steady-clock time it is handed over (wait until then)
  };
  /// read_start: when the frame's read began; media_ns: its time stamp in the recording; now: when it was
  /// decoded. Never throws.
  Times schedule(Nanos read_start, Nanos media_ns, Nanos now) {
    if (!started_) {
      started_ = true;
      t0_wall_ = read_start;
      t0_media_ = media_ns;
    }
    Times t;
    t.taken = t0_wall_ + (media_ns - t0_media_);
    t.due = t.taken + (now - read_start);
    return t;
  }

 private:
  bool started_ = false;
  Nanos t0_wall_ = 0, t0_media_ = 0;
};

}  // namespace sd
