#pragma once
// A V4L2 camera (/dev/videoN) as a frame source: MJPEG or YUYV negotiated at the configured size and rate,
// mmap streaming with N buffers, the driver's time stamps (CLOCK_MONOTONIC) on the pipeline's steady clock,
// frames decoded to BGR. A device lost mid-run (ENODEV, EIO: unplugged, reset) is reopened with a backoff
// while the run goes on; frame numbers stay gap-free across it.
//
// The device is reached through V4l2Io (libv4l2's v4l2_open/ioctl/mmap, with its format conversion off: the
// camera's own formats are used and decoded here), so that tests drive every path with an injected device.
// The logic that needs no device is in pure functions: chooseV4l2Format (from what a device offers),
// yuyvToBgr, mapV4l2Timestamp.
#include <atomic>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/time.h"
#include "io/frame_source.h"

struct timeval;

namespace sd {

/// A pixel format at a size and a rate, as a device offers it.
struct V4l2Format {
  std::uint32_t fourcc = 0;
  int width = 0, height = 0;
  double fps = 0;            ///< 0 when the device does not say
  std::string text() const;  ///< "MJPG 1280x720@30"
};

std::string fourccText(std::uint32_t fourcc);  ///< "MJPG", "YUYV"
std::uint32_t fourccOf(const std::string& four);

struct V4l2CameraOptions {
  std::string device = "/dev/video0";  ///< the device node
  int width = 1280;                    ///< wanted frame size
  int height = 720;
  double fps = 30;                    ///< wanted frame rate
  std::string format = "auto";        ///< "mjpeg", "yuyv", or "auto" (the one that reaches the size and rate)
  int buffers = 4;                    ///< mmap buffers queued to the driver
  double read_timeout_s = 2.0;        ///< no frame for this long: the device is taken as lost
  double reconnect_min_s = 0.2;       ///< first wait before reopening a lost device
  double reconnect_max_s = 5.0;       ///< the wait doubles up to this
  double reconnect_give_up_s = 0;     ///< stop trying after this long (0: for as long as the run goes on)
  std::atomic<bool>* stop = nullptr;  ///< set (SIGINT) to end a read that is waiting for the device

  std::string check() const;  ///< empty when usable, else what is wrong (naming the option)
};

/// The best of `offered` for `want` (only MJPG and YUYV are decoded): the exact size if offered, else the
/// nearest in area; then a rate reaching the wanted one (the lowest that does), else the highest; `format`
/// "mjpeg"/"yuyv" keeps only that one, "auto" prefers YUYV (no decoding loss) when it reaches size and rate,
/// else MJPEG. nullopt when nothing usable is offered.
std::optional<V4l2Format> chooseV4l2Format(const std::vector<V4l2Format>& offered,
                                           const V4l2CameraOptions& want);

/// YUYV 4:2:2 (Y0 U Y1 V per two pixels, BT.601 studio range as UVC cameras send) to BGR8. `stride` is the
/// bytes per row (>= 2 * width). Throws std::invalid_argument when the buffer is too short.
void yuyvToBgr(const std::uint8_t* data, std::size_t bytes, int width, int height, int stride, cv::Mat& bgr);

/// A buffer's time stamp on the steady clock (std::chrono::steady_clock is CLOCK_MONOTONIC on Linux):
/// monotonic stamps as they are; others (a driver with CLOCK_REALTIME or unknown stamps) by the offset
/// between the two clocks now; a zero stamp or one in the future: `now_steady_ns`.
Nanos mapV4l2Timestamp(std::int64_t sec, std::int64_t usec, std::uint32_t buffer_flags, Nanos now_steady_ns,
                       Nanos now_realtime_ns);

/// The device calls, so that tests can inject a device.
class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int open(const std::string& path) = 0;  ///< fd, or -1 with errno
  virtual int close(int fd) = 0;
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;          ///< -1 with errno on failure
  virtual void* mmap(std::size_t length, int fd, std::int64_t offset) = 0;  ///< MAP_FAILED with errno
  virtual int munmap(void* start, std::size_t length) = 0;
  /// Waits until a buffer can be dequeued: > 0 ready, 0 timeout, < 0 error (errno); POLLERR/POLLHUP: -1 with
  /// errno ENODEV.
  virtual int poll(int fd, int timeout_ms) = 0;
};
/// The real device, through libv4l2.
std::shared_ptr<V4l2Io> libv4l2Io();

/// A device and what it offers.
struct V4l2DeviceInfo {
  std::string path;
  std::string card, driver, bus;
  bool capture = false;  ///< a video capture device with streaming I/O
  std::vector<V4l2Format> formats;
  std::string error;  ///< why it could not be queried (busy, no permission, not V4L2)
};

/// What one opened device offers (every pixel format, discrete and stepwise sizes, their frame intervals).
std::vector<V4l2Format> enumerateV4l2Formats(V4l2Io& io, int fd);
/// Every /dev/video* (sorted by number) and what it offers.
std::vector<V4l2DeviceInfo> listV4l2Devices(V4l2Io& io, const std::string& dev_dir = "/dev");

class V4l2Camera : public FrameSource {
 public:
  /// Opens and negotiates; throws std::runtime_error with one line naming the device: no such device, busy,
  /// no permission, not a V4L2 capture device, no usable format (listing what it offers).
  explicit V4l2Camera(V4l2CameraOptions options, std::shared_ptr<V4l2Io> io = libv4l2Io());
  ~V4l2Camera() override;

  FrameRead read() override;
  std::optional<std::int64_t> frameCount() const override { return std::nullopt; }
  std::optional<double> frameRate() const override {
    return fmt_.fps > 0 ? std::optional<double>(fmt_.fps) : std::nullopt;
  }
  std::string describe() const override;

  const V4l2Format& format() const { return fmt_; }  ///< what was negotiated
  int reconnects() const { return reconnects_; }
  std::int64_t decodeErrors() const { return decode_errors_; }  ///< corrupt MJPEG frames skipped

 private:
  void openDevice();  ///< throws with the one-line message
  void closeDevice();
  bool reconnect(std::string& why);  ///< false: gave up or stopped
  bool stopping() const { return opt_.stop && opt_.stop->load(); }

  V4l2CameraOptions opt_;
  std::shared_ptr<V4l2Io> io_;
  int fd_ = -1;
  V4l2Format fmt_;
  int stride_ = 0;
  struct Buffer {
    void* start = nullptr;
    std::size_t length = 0;
  };
  std::vector<Buffer> buffers_;
  std::uint64_t seq_ = 0;
  int reconnects_ = 0;
  std::int64_t decode_errors_ = 0;
  bool done_ = false;
  FrameRead final_;
};

}  // namespace sd
