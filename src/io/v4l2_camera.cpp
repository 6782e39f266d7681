#include "io/v4l2_camera.h"

#include <fcntl.h>
#include <libv4l2.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <thread>

namespace sd {

std::string fourccText(std::uint32_t f) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((f >> (8 * i)) & 0xff);
    s += (c >= 32 && c < 127) ? c : '?';
  }
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

std::uint32_t fourccOf(const std::string& four) {
  std::uint32_t f = 0;
  for (int i = 0; i < 4; ++i) {
    const unsigned char c = i < static_cast<int>(four.size()) ? static_cast<unsigned char>(four[i]) : ' ';
    f |= static_cast<std::uint32_t>(c) << (8 * i);
  }
  return f;
}

std::string V4l2Format::text() const {
  char buf[64];
  if (fps > 0)
    std::snprintf(buf, sizeof buf, "%s %dx%d@%g", fourccText(fourcc).c_str(), width, height, fps);
  else
    std::snprintf(buf, sizeof buf, "%s %dx%d", fourccText(fourcc).c_str(), width, height);
  return buf;
}

std::string V4l2CameraOptions::check() const {
  if (device.empty()) return "device: empty";
  if (width <= 0 || height <= 0) return "size: must be positive";
  if (!(fps > 0)) return "fps: must be positive";
  if (format != "auto" && format != "mjpeg" && format != "yuyv")
    return "format: '" + format + "' is not auto, mjpeg or yuyv";
  if (buffers < 2 || buffers > 32) return "buffers: " + std::to_string(buffers) + " is not in [2, 32]";
  if (!(read_timeout_s > 0)) return "read_timeout_s: must be positive";
  if (!(reconnect_min_s > 0) || reconnect_max_s < reconnect_min_s)
    return "reconnect_min_s/max_s: 0 < min <= max";
  if (reconnect_give_up_s < 0) return "reconnect_give_up_s: must not be negative";
  return {};
}

std::optional<V4l2Format> chooseV4l2Format(const std::vector<V4l2Format>& offered,
                                           const V4l2CameraOptions& want) {
  const std::uint32_t mjpg = V4L2_PIX_FMT_MJPEG, yuyv = V4L2_PIX_FMT_YUYV;
  std::optional<V4l2Format> best;
  std::tuple<double, double, int, double> best_score{};
  const double want_area = static_cast<double>(want.width) * want.height;
  for (const V4l2Format& f : offered) {
    if (f.fourcc != mjpg && f.fourcc != yuyv) continue;
    if (want.format == "mjpeg" && f.fourcc != mjpg) continue;
    if (want.format == "yuyv" && f.fourcc != yuyv) continue;
    if (f.width <= 0 || f.height <= 0) continue;
    const bool exact = f.width == want.width && f.height == want.height;
    const double size_cost =
        exact ? 0.0 : 1.0 + std::abs(std::log(static_cast<double>(f.width) * f.height / want_area));
    const double shortfall = f.fps > 0 ? std::max(0.0, want.fps - f.fps - 1e-6) : 0.0;
    const int pref = f.fourcc == yuyv ? 0 : 1;  // YUYV: no compression loss, no decoding
    const double excess = f.fps > 0 ? std::max(0.0, f.fps - want.fps) : 0.0;
    const auto score = std::make_tuple(size_cost, shortfall, pref, excess);
    if (!best || score < best_score) {
      best = f;
      best_score = score;
    }
  }
  return best;
}

void yuyvToBgr(const std::uint8_t* data, std::size_t bytes, int width, int height, int stride, cv::Mat& bgr) {
  if (width <= 0 || height <= 0 || width % 2 != 0) throw std::invalid_argument("YUYV: bad size");
  if (stride < 2 * width) throw std::invalid_argument("YUYV: stride shorter than a row");
  if (bytes < static_cast<std::size_t>(stride) * (height - 1) + 2 * static_cast<std::size_t>(width))
    throw std::invalid_argument("YUYV: " + std::to_string(bytes) + " bytes for a " + std::to_string(width) +
                                "x" + std::to_string(height) + " frame");
  const cv::Mat yuyv(height, width, CV_8UC2, const_cast<std::uint8_t*>(data),
                     static_cast<std::size_t>(stride));
  cv::cvtColor(yuyv, bgr, cv::COLOR_YUV2BGR_YUYV);
}

Nanos mapV4l2Timestamp(std::int64_t sec, std::int64_t usec, std::uint32_t flags, Nanos now_steady_ns,
                       Nanos now_realtime_ns) {
  const Nanos ns = sec * 1'000'000'000 + usec * 1'000;
  if (ns <= 0) return now_steady_ns;
  Nanos t = ns;
  if ((flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) != V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
    t = ns - now_realtime_ns + now_steady_ns;  // a wall-clock stamp: by the clocks' offset now
  // a stamp in the future or older than 10 s is not this frame's capture time
  if (t > now_steady_ns || now_steady_ns - t > 10'000'000'000) return now_steady_ns;
  return t;
}

// ---- libv4l2 ----

namespace {

class LibV4l2Io : public V4l2Io {
 public:
  int open(const std::string& path) override {
    const int fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return -1;
    // not V4L2 (a regular file, /dev/null): the plain fd, so that the caller's VIDIOC_QUERYCAP says so and
    // libv4l2 prints nothing of its own
    v4l2_capability cap{};
    if (::ioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) return fd;
    // libv4l2 on the fd, its format conversion off: the camera's own formats, decoded here
    const int v = v4l2_fd_open(fd, V4L2_DISABLE_CONVERSION);
    return v < 0 ? fd : v;
  }
  int close(int fd) override { return v4l2_close(fd); }
  int ioctl(int fd, unsigned long request, void* arg) override {
    int r;
    do r = v4l2_ioctl(fd, request, arg);
    while (r < 0 && errno == EINTR);
    return r;
  }
  void* mmap(std::size_t length, int fd, std::int64_t offset) override {
    return v4l2_mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
  }
  int munmap(void* start, std::size_t length) override { return v4l2_munmap(start, length); }
  int poll(int fd, int timeout_ms) override {
    pollfd p{fd, POLLIN, 0};
    int r;
    do r = ::poll(&p, 1, timeout_ms);
    while (r < 0 && errno == EINTR);
    if (r > 0 && (p.revents & (POLLERR | POLLHUP | POLLNVAL)) && !(p.revents & POLLIN)) {
      errno = ENODEV;
      return -1;
    }
    return r;
  }
};

bool deviceLost(int e) { return e == ENODEV || e == EIO || e == ENXIO || e == ESHUTDOWN; }

std::string capsName(const v4l2_capability& cap, const char* field) {
  const auto* p = field == std::string("card")     ? cap.card
                  : field == std::string("driver") ? cap.driver
                                                   : cap.bus_info;
  return std::string(reinterpret_cast<const char*>(p), strnlen(reinterpret_cast<const char*>(p), 32));
}

}  // namespace

std::shared_ptr<V4l2Io> libv4l2Io() { return std::make_shared<LibV4l2Io>(); }

std::vector<V4l2Format> enumerateV4l2Formats(V4l2Io& io, int fd) {
  std::vector<V4l2Format> out;
  for (std::uint32_t i = 0; i < 64; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (io.ioctl(fd, VIDIOC_ENUM_FMT, &d) < 0) break;
    std::vector<std::pair<int, int>> sizes;
    for (std::uint32_t j = 0; j < 256; ++j) {
      v4l2_frmsizeenum s{};
      s.index = j;
      s.pixel_format = d.pixelformat;
      if (io.ioctl(fd, VIDIOC_ENUM_FRAMESIZES, &s) < 0) break;
      if (s.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        sizes.emplace_back(s.discrete.width, s.discrete.height);
      } else {  // stepwise / continuous: the two ends
        sizes.emplace_back(s.stepwise.min_width, s.stepwise.min_height);
        sizes.emplace_back(s.stepwise.max_width, s.stepwise.max_height);
        break;
      }
    }
    if (sizes.empty()) out.push_back({d.pixelformat, 0, 0, 0});
    for (const auto& [w, h] : sizes) {
      bool any = false;
      for (std::uint32_t k = 0; k < 64; ++k) {
        v4l2_frmivalenum iv{};
        iv.index = k;
        iv.pixel_format = d.pixelformat;
        iv.width = static_cast<std::uint32_t>(w);
        iv.height = static_cast<std::uint32_t>(h);
        if (io.ioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) < 0) break;
        const v4l2_fract fr = iv.type == V4L2_FRMIVAL_TYPE_DISCRETE ? iv.discrete : iv.stepwise.min;
        if (fr.numerator > 0) {
          out.push_back({d.pixelformat, w, h, static_cast<double>(fr.denominator) / fr.numerator});
          any = true;
        }
        if (iv.type != V4L2_FRMIVAL_TYPE_DISCRETE) break;
      }
      if (!any) out.push_back({d.pixelformat, w, h, 0});
    }
  }
  return out;
}

std::vector<V4l2DeviceInfo> listV4l2Devices(V4l2Io& io, const std::string& dev_dir) {
  namespace fs = std::filesystem;
  std::vector<std::pair<int, std::string>> nodes;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dev_dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("video", 0) != 0) continue;
    char* end = nullptr;
    const long n = std::strtol(name.c_str() + 5, &end, 10);
    if (end == name.c_str() + 5 || *end != '\0') continue;
    nodes.emplace_back(static_cast<int>(n), e.path().string());
  }
  std::sort(nodes.begin(), nodes.end());
  std::vector<V4l2DeviceInfo> out;
  for (const auto& [n, path] : nodes) {
    V4l2DeviceInfo info;
    info.path = path;
    const int fd = io.open(path);
    if (fd < 0) {
      info.error = errno == EBUSY ? "busy (another program is using it)" : std::strerror(errno);
      out.push_back(info);
      continue;
    }
    v4l2_capability cap{};
    if (io.ioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) {
      info.error = "not a V4L2 capture device";
    } else {
      info.card = capsName(cap, "card");
      info.driver = capsName(cap, "driver");
      info.bus = capsName(cap, "bus");
      const std::uint32_t caps =
          (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
      info.capture = (caps & V4L2_CAP_VIDEO_CAPTURE) && (caps & V4L2_CAP_STREAMING);
      if (info.capture) info.formats = enumerateV4l2Formats(io, fd);
    }
    io.close(fd);
    out.push_back(info);
  }
  return out;
}

// ---- the camera ----

V4l2Camera::V4l2Camera(V4l2CameraOptions options, std::shared_ptr<V4l2Io> io)
    : opt_(std::move(options)), io_(std::move(io)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("camera: " + err);
  openDevice();
}

V4l2Camera::~V4l2Camera() { closeDevice(); }

std::string V4l2Camera::describe() const {
  return "camera " + opt_.device + " (" + fmt_.text() + ", " + std::to_string(buffers_.size()) + " buffers)";
}

void V4l2Camera::openDevice() {
  const std::string& dev = opt_.device;
  const int fd = io_->open(dev);
  if (fd < 0) {
    const int e = errno;
    if (e == ENOENT || e == ENODEV || e == ENXIO) throw std::runtime_error(dev + ": no such device");
    if (e == EBUSY) throw std::runtime_error(dev + ": device is busy (another program is using the camera)");
    if (e == EACCES || e == EPERM)
      throw std::runtime_error(dev + ": permission denied (is the user in the 'video' group?)");
    if (e == EISDIR) throw std::runtime_error(dev + ": not a V4L2 capture device (a folder)");
    throw std::runtime_error(dev + ": cannot open: " + std::strerror(e));
  }
  fd_ = fd;
  auto fail = [&](const std::string& why) {
    closeDevice();
    throw std::runtime_error(dev + ": " + why);
  };
  v4l2_capability cap{};
  if (io_->ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) {
    if (errno == EBUSY) fail("device is busy (another program is using the camera)");
    fail("not a V4L2 capture device");
  }
  const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) fail("not a V4L2 capture device (" + capsName(cap, "card") + ")");
  if (!(caps & V4L2_CAP_STREAMING)) fail("no streaming I/O (" + capsName(cap, "card") + ")");

  const std::vector<V4l2Format> offered = enumerateV4l2Formats(*io_, fd_);
  const auto chosen = chooseV4l2Format(offered, opt_);
  auto offers = [&] {
    std::string s;
    for (const auto& f : offered) s += (s.empty() ? "" : ", ") + f.text();
    return s.empty() ? std::string("nothing") : s;
  };
  if (!chosen)
    fail("no usable format for " + std::to_string(opt_.width) + "x" + std::to_string(opt_.height) + "@" +
         std::to_string(static_cast<int>(opt_.fps)) + " (format " + opt_.format +
         "; MJPG and YUYV are decoded); the device offers: " + offers());

  v4l2_format f{};
  f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  f.fmt.pix.width = static_cast<std::uint32_t>(chosen->width);
  f.fmt.pix.height = static_cast<std::uint32_t>(chosen->height);
  f.fmt.pix.pixelformat = chosen->fourcc;
  f.fmt.pix.field = V4L2_FIELD_ANY;
  if (io_->ioctl(fd_, VIDIOC_S_FMT, &f) < 0) {
    if (errno == EBUSY) fail("device is busy (another program is streaming from it)");
    fail("setting " + chosen->text() + " failed: " + std::strerror(errno));
  }
  if (f.fmt.pix.pixelformat != chosen->fourcc)
    fail("asked for " + chosen->text() + ", the driver set " + fourccText(f.fmt.pix.pixelformat) +
         "; the device offers: " + offers());
  fmt_ = *chosen;
  fmt_.width = static_cast<int>(f.fmt.pix.width);
  fmt_.height = static_cast<int>(f.fmt.pix.height);
  stride_ = static_cast<int>(f.fmt.pix.bytesperline);
  if (stride_ <= 0) stride_ = 2 * fmt_.width;

  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe.numerator = 1000;
  parm.parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(std::lround(opt_.fps * 1000));
  if (io_->ioctl(fd_, VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0)
    fmt_.fps = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
               parm.parm.capture.timeperframe.numerator;

  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(opt_.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (io_->ioctl(fd_, VIDIOC_REQBUFS, &req) < 0) {
    if (errno == EBUSY) fail("device is busy (another program is streaming from it)");
    fail(std::string("no mmap streaming: ") + std::strerror(errno));
  }
  if (req.count < 2)
    fail("the driver gave " + std::to_string(req.count) + " buffer(s); at least 2 are needed");
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (io_->ioctl(fd_, VIDIOC_QUERYBUF, &b) < 0)
      fail(std::string("VIDIOC_QUERYBUF: ") + std::strerror(errno));
    void* p = io_->mmap(b.length, fd_, b.m.offset);
    if (p == MAP_FAILED) fail(std::string("mmap: ") + std::strerror(errno));
    buffers_.push_back({p, b.length});
    if (io_->ioctl(fd_, VIDIOC_QBUF, &b) < 0) fail(std::string("VIDIOC_QBUF: ") + std::strerror(errno));
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (io_->ioctl(fd_, VIDIOC_STREAMON, &type) < 0)
    fail(std::string("VIDIOC_STREAMON: ") + std::strerror(errno));
}

void V4l2Camera::closeDevice() {
  if (fd_ < 0) return;
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  io_->ioctl(fd_, VIDIOC_STREAMOFF, &type);
  for (const Buffer& b : buffers_) io_->munmap(b.start, b.length);
  buffers_.clear();
  v4l2_requestbuffers req{};
  req.count = 0;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  io_->ioctl(fd_, VIDIOC_REQBUFS, &req);
  io_->close(fd_);
  fd_ = -1;
}

bool V4l2Camera::reconnect(std::string& why) {
  closeDevice();
  const auto t0 = std::chrono::steady_clock::now();
  double wait = opt_.reconnect_min_s;
  std::string last;
  for (;;) {
    // the backoff itself: waits in slices so that a stop request ends it
    const Nanos until = steadyNowNs() + sToNs(wait);
    for (Nanos now = steadyNowNs(); now < until; now = steadyNowNs()) {
      if (stopping()) return false;
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::min<Nanos>(50'000'000, until - now)));
    }
    if (stopping()) return false;
    try {
      openDevice();
      ++reconnects_;
      return true;
    } catch (const std::runtime_error& e) {
      last = e.what();
    }
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (opt_.reconnect_give_up_s > 0 && waited >= opt_.reconnect_give_up_s) {
      why += "; not back after " + std::to_string(static_cast<int>(waited)) + " s (" + last + ")";
      return false;
    }
    wait = std::min(wait * 2, opt_.reconnect_max_s);
  }
}

FrameRead V4l2Camera::read() {
  if (done_) return final_;
  auto finish = [&](FrameRead r) {
    done_ = true;
    final_ = r;
    return r;
  };
  for (;;) {
    if (stopping()) return finish(FrameRead::end());
    std::string lost;
    if (fd_ < 0) lost = opt_.device + ": device lost";
    if (lost.empty()) {
      const int pr = io_->poll(fd_, static_cast<int>(opt_.read_timeout_s * 1000));
      if (pr == 0) {
        lost = opt_.device + ": no frame for " + std::to_string(opt_.read_timeout_s) + " s";
      } else if (pr < 0) {
        if (!deviceLost(errno))
          return finish(FrameRead::fail(opt_.device + ": poll: " + std::strerror(errno)));
        lost = opt_.device + ": device lost (" + std::strerror(errno) + ")";
      }
    }
    v4l2_buffer b{};
    if (lost.empty()) {
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      if (io_->ioctl(fd_, VIDIOC_DQBUF, &b) < 0) {
        if (errno == EAGAIN) continue;
        if (!deviceLost(errno))
          return finish(FrameRead::fail(opt_.device + ": VIDIOC_DQBUF: " + std::strerror(errno)));
        lost = opt_.device + ": device lost (" + std::strerror(errno) + ")";
      }
    }
    if (!lost.empty()) {
      if (!reconnect(lost)) return finish(stopping() ? FrameRead::end() : FrameRead::fail(lost));
      continue;
    }
    const Nanos now = steadyNowNs();
    auto frame = std::make_shared<Frame>();
    bool ok = b.index < buffers_.size() && !(b.flags & V4L2_BUF_FLAG_ERROR);
    if (ok) {
      const auto* data = static_cast<const std::uint8_t*>(buffers_[b.index].start);
      const std::size_t used = std::min<std::size_t>(b.bytesused, buffers_[b.index].length);
      try {
        if (fmt_.fourcc == V4L2_PIX_FMT_YUYV) {
          yuyvToBgr(data, used, fmt_.width, fmt_.height, stride_, frame->image);
        } else {
          frame->image = cv::imdecode(
              cv::Mat(1, static_cast<int>(used), CV_8U, const_cast<std::uint8_t*>(data)), cv::IMREAD_COLOR);
        }
      } catch (const std::exception&) {
        frame->image.release();
      }
      ok = !frame->image.empty();
    }
    if (b.index < buffers_.size() && io_->ioctl(fd_, VIDIOC_QBUF, &b) < 0 && deviceLost(errno))
      closeDevice();  // reopened at the next read
    if (!ok) {
      ++decode_errors_;  // a corrupt or short frame: the next one
      continue;
    }
    frame->seq = seq_++;
    frame->t_capture_ns = now;
    frame->t_media_ns = mapV4l2Timestamp(b.timestamp.tv_sec, b.timestamp.tv_usec, b.flags, now, utcNowNs());
    return FrameRead::ok(std::move(frame));
  }
}

}  // namespace sd
