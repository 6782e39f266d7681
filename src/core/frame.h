#pragma once
// A camera frame as it travels through the pipeline.
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>

#include "core/geo_pose.h"
#include "core/time.h"

namespace sd {

struct Frame {
  std::uint64_t seq = 0;   ///< gap-free sequence id assigned by the frame source, from 0
  Nanos t_capture_ns = 0;  ///< steady-clock time at which the frame entered the system
  Nanos t_media_ns = 0;    ///< the source's own time stamp (PTS, V4L2 time stamp, CSV time), for pose lookup
  cv::Mat image;           ///< BGR, 8 bits per channel
  std::optional<GeoPose> pose;  ///< pose guess at t_media_ns, when known
};

using FramePtr = std::shared_ptr<const Frame>;

}  // namespace sd
