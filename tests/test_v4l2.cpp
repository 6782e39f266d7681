// The V4L2 camera source (io/v4l2_camera.h): its pure functions (format choice, YUYV -> BGR, time stamps),
// the whole capture path against an injected device (negotiation, mmap buffers, device loss and reconnect),
// and the error paths on real files (a missing node, /dev/null, a regular file). There is no camera on the
// build machines; an opt-in test captures 100 frames where /dev/video0 exists (SAFEDRIVE_V4L2_DEVICE).
#include <doctest/doctest.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <deque>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/v4l2_camera.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

V4l2Format fmt(const char* four, int w, int h, double fps) { return {fourccOf(four), w, h, fps}; }

V4l2CameraOptions want(int w, int h, double fps, const std::string& format = "auto") {
  V4l2CameraOptions o;
  o.width = w;
  o.height = h;
  o.fps = fps;
  o.format = format;
  return o;
}

/// A UVC-like camera in memory: offers `formats`, fills YUYV buffers with a grey level that rises by 10 each
/// frame, stamps them on the monotonic clock; can be made to vanish (ENODEV) after a number of frames and to
/// refuse `reopen_failures` opens (ENOENT) before it comes back.
class FakeCamera : public V4l2Io {
 public:
  std::vector<V4l2Format> formats = {{V4L2_PIX_FMT_YUYV, 64, 48, 30}, {V4L2_PIX_FMT_MJPEG, 64, 48, 30}};
  int lose_after = -1;       ///< frames delivered before the device vanishes (-1: never)
  int reopen_failures = 0;   ///< opens that fail with ENOENT after it vanished
  int open_errno = 0;        ///< every open fails with this (0: none)
  bool capture_caps = true;  ///< a video capture device
  std::atomic<bool>* stop_after_failures = nullptr;  ///< set once the refused opens are used up
  int corrupt_frame = -1;                            ///< MJPEG: this frame's bytes are no JPEG
  int opens = 0, frames = 0, streamons = 0, mapped = 0;
  std::uint32_t set_fourcc = 0;
  int set_w = 0, set_h = 0;

  int open(const std::string&) override {
    ++opens;
    if (open_errno) return errno = open_errno, -1;
    if (gone_ && reopen_failures > 0) {
      if (--reopen_failures == 0 && stop_after_failures) stop_after_failures->store(true);
      return errno = ENOENT, -1;
    }
    gone_ = false;
    return 42;
  }
  int close(int) override { return 0; }
  void* mmap(std::size_t length, int, std::int64_t offset) override {
    const auto i = static_cast<std::size_t>(offset / 4096);
    REQUIRE(i < bufs_.size());
    REQUIRE(length == bufs_[i].size());
    ++mapped;
    return bufs_[i].data();
  }
  int munmap(void*, std::size_t) override {
    --mapped;
    return 0;
  }
  int poll(int, int) override {
    if (gone_) return errno = ENODEV, -1;
    return queued_.empty() ? 0 : 1;
  }
  int ioctl(int, unsigned long req, void* arg) override {
    if (gone_ && req != VIDIOC_STREAMOFF && req != VIDIOC_REQBUFS) return errno = ENODEV, -1;
    switch (req) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        std::memset(c, 0, sizeof *c);
        std::strcpy(reinterpret_cast<char*>(c->card), "Fake UVC Camera");
        std::strcpy(reinterpret_cast<char*>(c->driver), "fake");
        c->capabilities = V4L2_CAP_DEVICE_CAPS | V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
        c->device_caps = capture_caps ? (V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING) : V4L2_CAP_META_CAPTURE;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* d = static_cast<v4l2_fmtdesc*>(arg);
        std::vector<std::uint32_t> fourccs;
        for (const auto& f : formats)
          if (std::find(fourccs.begin(), fourccs.end(), f.fourcc) == fourccs.end())
            fourccs.push_back(f.fourcc);
        if (d->index >= fourccs.size()) return errno = EINVAL, -1;
        d->pixelformat = fourccs[d->index];
        return 0;
      }
      case VIDIOC_ENUM_FRAMESIZES: {
        auto* s = static_cast<v4l2_frmsizeenum*>(arg);
        std::vector<std::pair<int, int>> sizes;
        for (const auto& f : formats)
          if (f.fourcc == s->pixel_format &&
              std::find(sizes.begin(), sizes.end(), std::make_pair(f.width, f.height)) == sizes.end())
            sizes.emplace_back(f.width, f.height);
        if (s->index >= sizes.size()) return errno = EINVAL, -1;
        s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
        s->discrete.width = static_cast<std::uint32_t>(sizes[s->index].first);
        s->discrete.height = static_cast<std::uint32_t>(sizes[s->index].second);
        return 0;
      }
      case VIDIOC_ENUM_FRAMEINTERVALS: {
        auto* iv = static_cast<v4l2_frmivalenum*>(arg);
        std::vector<double> rates;
        for (const auto& f : formats)
          if (f.fourcc == iv->pixel_format && f.width == static_cast<int>(iv->width) &&
              f.height == static_cast<int>(iv->height))
            rates.push_back(f.fps);
        if (iv->index >= rates.size()) return errno = EINVAL, -1;
        iv->type = V4L2_FRMIVAL_TYPE_DISCRETE;
        iv->discrete.numerator = 1000;
        iv->discrete.denominator = static_cast<std::uint32_t>(rates[iv->index] * 1000);
        return 0;
      }
      case VIDIOC_S_FMT: {
        auto* f = static_cast<v4l2_format*>(arg);
        set_fourcc = f->fmt.pix.pixelformat;
        set_w = static_cast<int>(f->fmt.pix.width);
        set_h = static_cast<int>(f->fmt.pix.height);
        f->fmt.pix.bytesperline = static_cast<std::uint32_t>(2 * set_w);
        f->fmt.pix.sizeimage = static_cast<std::uint32_t>(2 * set_w * set_h);
        return 0;
      }
      case VIDIOC_S_PARM:
        return 0;
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->count == 0) {
          bufs_.clear();
          queued_.clear();
          return 0;
        }
        r->count = std::min<std::uint32_t>(r->count, 8);
        bufs_.assign(r->count, std::vector<std::uint8_t>(static_cast<std::size_t>(2 * set_w * set_h)));
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= bufs_.size()) return errno = EINVAL, -1;
        b->length = static_cast<std::uint32_t>(bufs_[b->index].size());
        b->m.offset = b->index * 4096;
        return 0;
      }
      case VIDIOC_QBUF: {
        const auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= bufs_.size()) return errno = EINVAL, -1;
        queued_.push_back(b->index);
        return 0;
      }
      case VIDIOC_DQBUF: {
        if (lose_after >= 0 && frames >= lose_after && !lost_once_) {
          lost_once_ = true;
          gone_ = true;
          return errno = ENODEV, -1;
        }
        if (queued_.empty()) return errno = EAGAIN, -1;
        auto* b = static_cast<v4l2_buffer*>(arg);
        b->index = queued_.front();
        queued_.pop_front();
        auto& buf = bufs_[b->index];
        const std::uint8_t y = static_cast<std::uint8_t>(16 + 10 * (frames % 20));
        if (set_fourcc == V4L2_PIX_FMT_MJPEG) {
          std::vector<std::uint8_t> jpg;
          cv::imencode(".jpg", cv::Mat(set_h, set_w, CV_8UC3, cv::Scalar(y, y, y)), jpg);
          if (frames == corrupt_frame) std::fill(jpg.begin(), jpg.end(), 0x55);
          REQUIRE(jpg.size() <= buf.size());
          std::copy(jpg.begin(), jpg.end(), buf.begin());
          b->bytesused = static_cast<std::uint32_t>(jpg.size());
        } else {
          for (std::size_t i = 0; i < buf.size(); i += 2) {
            buf[i] = y;
            buf[i + 1] = 128;  // U and V neutral: grey
          }
          b->bytesused = static_cast<std::uint32_t>(buf.size());
        }
        b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
        const Nanos t = steadyNowNs() - 5'000'000;  // captured 5 ms ago
        b->timestamp.tv_sec = t / 1'000'000'000;
        b->timestamp.tv_usec = (t % 1'000'000'000) / 1000;
        ++frames;
        return 0;
      }
      case VIDIOC_STREAMON:
        ++streamons;
        return 0;
      case VIDIOC_STREAMOFF:
        return 0;
      default:
        return errno = ENOTTY, -1;
    }
  }

 private:
  std::vector<std::vector<std::uint8_t>> bufs_;
  std::deque<std::uint32_t> queued_;
  bool gone_ = false, lost_once_ = false;
};

}  // namespace

TEST_CASE("v4l2 format choice: exact size first, then the rate, YUYV before MJPEG only when it keeps up") {
  const std::vector<V4l2Format> uvc = {fmt("YUYV", 640, 480, 30),  fmt("YUYV", 1280, 720, 10),
                                       fmt("MJPG", 640, 480, 30),  fmt("MJPG", 1280, 720, 30),
                                       fmt("MJPG", 1280, 720, 60), fmt("MJPG", 1920, 1080, 30),
                                       fmt("H264", 1280, 720, 30)};
  // 1280x720@30: YUYV does only 10 there, so MJPEG at the lowest rate that reaches 30
  auto f = chooseV4l2Format(uvc, want(1280, 720, 30));
  REQUIRE(f);
  CHECK(f->text() == "MJPG 1280x720@30");
  // 640x480@30: both keep up, YUYV wins (no compression)
  CHECK(chooseV4l2Format(uvc, want(640, 480, 30))->text() == "YUYV 640x480@30");
  CHECK(chooseV4l2Format(uvc, want(640, 480, 30, "mjpeg"))->text() == "MJPG 640x480@30");
  // yuyv forced at 720p: the size first, the rate it has
  CHECK(chooseV4l2Format(uvc, want(1280, 720, 30, "yuyv"))->text() == "YUYV 1280x720@10");
  // a size not offered: the nearest in area (1280x720 for 1280x800)
  CHECK(chooseV4l2Format(uvc, want(1280, 800, 30))->text() == "MJPG 1280x720@30");
  // 60 fps wanted
  CHECK(chooseV4l2Format(uvc, want(1280, 720, 60))->text() == "MJPG 1280x720@60");
  // nothing decodable
  CHECK_FALSE(chooseV4l2Format({fmt("H264", 1280, 720, 30), fmt("GREY", 640, 480, 30)}, want(1280, 720, 30)));
  CHECK_FALSE(chooseV4l2Format({}, want(1280, 720, 30)));
  CHECK(fourccText(V4L2_PIX_FMT_MJPEG) == "MJPG");
  CHECK(fourccOf("YUYV") == V4L2_PIX_FMT_YUYV);
}

TEST_CASE("v4l2 YUYV -> BGR: BT.601 grey, colours and the row stride") {
  // 4x2 pixels, stride 12 bytes (4 bytes of padding per row)
  std::vector<std::uint8_t> buf(12 * 2, 0xEE);
  auto put = [&](int row, int pair, std::uint8_t y0, std::uint8_t u, std::uint8_t y1, std::uint8_t v) {
    std::uint8_t* p = buf.data() + row * 12 + pair * 4;
    p[0] = y0;
    p[1] = u;
    p[2] = y1;
    p[3] = v;
  };
  put(0, 0, 128, 128, 128, 128);  // mid grey
  put(0, 1, 16, 128, 235, 128);   // black, white
  put(1, 0, 81, 90, 81, 240);     // BT.601 red (Y 81, Cb 90, Cr 240)
  put(1, 1, 41, 240, 41, 110);    // BT.601 blue (Y 41, Cb 240, Cr 110)
  cv::Mat bgr;
  yuyvToBgr(buf.data(), buf.size(), 4, 2, 12, bgr);
  REQUIRE(bgr.size() == cv::Size(4, 2));
  REQUIRE(bgr.type() == CV_8UC3);
  auto px = [&](int r, int c) { return bgr.at<cv::Vec3b>(r, c); };
  for (int k = 0; k < 3; ++k) CHECK(std::abs(px(0, 0)[k] - 128) <= 8);
  CHECK(px(0, 2)[1] < 30);   // black
  CHECK(px(0, 3)[1] > 225);  // white
  CHECK(px(1, 0)[2] > 200);  // red: R high, G and B low
  CHECK(px(1, 0)[1] < 60);
  CHECK(px(1, 0)[0] < 60);
  CHECK(px(1, 2)[0] > 200);  // blue
  CHECK(px(1, 2)[2] < 60);
  // a short buffer is refused, not read past
  CHECK(errorOf([&] { yuyvToBgr(buf.data(), 12 + 7, 4, 2, 12, bgr); }).find("bytes") != std::string::npos);
  CHECK(errorOf([&] { yuyvToBgr(buf.data(), buf.size(), 4, 2, 6, bgr); }).find("stride") !=
        std::string::npos);
}

TEST_CASE("v4l2 time stamps: monotonic as they are, wall-clock by the offset, nonsense -> now") {
  const Nanos steady = 5'000'000'000'000, real = 1'700'000'000'000'000'000;
  // monotonic, 20 ms before now
  CHECK(mapV4l2Timestamp(4999, 980'000, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, steady, real) ==
        steady - 20'000'000);
  // a CLOCK_REALTIME stamp 30 ms ago
  const Nanos r = real - 30'000'000;
  CHECK(mapV4l2Timestamp(r / 1'000'000'000, (r % 1'000'000'000) / 1000, V4L2_BUF_FLAG_TIMESTAMP_COPY, steady,
                         real) == steady - 30'000'000);
  // zero, in the future, or absurdly old: the receive time
  CHECK(mapV4l2Timestamp(0, 0, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, steady, real) == steady);
  CHECK(mapV4l2Timestamp(5001, 0, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, steady, real) == steady);
  CHECK(mapV4l2Timestamp(100, 0, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, steady, real) == steady);
}

TEST_CASE("v4l2 camera (injected device): negotiates, streams from mmap buffers, decodes, stamps") {
  auto cam = std::make_shared<FakeCamera>();
  V4l2CameraOptions o = want(64, 48, 30);
  o.buffers = 4;
  V4l2Camera c(o, cam);
  CHECK(cam->set_fourcc == V4L2_PIX_FMT_YUYV);
  CHECK(cam->set_w == 64);
  CHECK(cam->mapped == 4);
  CHECK(cam->streamons == 1);
  CHECK(c.describe().find("YUYV 64x48@30") != std::string::npos);
  Nanos prev = 0;
  for (int i = 0; i < 30; ++i) {  // more frames than buffers: each is queued back after use
    const Nanos before = steadyNowNs();
    FrameRead r = c.read();
    REQUIRE(r.status == FrameStatus::kFrame);
    CHECK(r.frame->seq == static_cast<std::uint64_t>(i));
    CHECK(r.frame->image.size() == cv::Size(64, 48));
    const int grey = 16 + 10 * (i % 20);
    CHECK(std::abs(r.frame->image.at<cv::Vec3b>(10, 10)[1] - (grey - 16) * 255 / 219) <= 3);
    // the driver's stamp (5 ms before the dequeue), on the steady clock
    CHECK(r.frame->t_media_ns < r.frame->t_capture_ns);
    CHECK(r.frame->t_media_ns > before - 10'000'000);
    CHECK(r.frame->t_media_ns >= prev);
    prev = r.frame->t_media_ns;
  }
}

TEST_CASE("v4l2 camera (injected device): MJPEG decoded to BGR, a corrupt frame skipped without a gap") {
  auto cam = std::make_shared<FakeCamera>();
  cam->formats = {fmt("MJPG", 64, 48, 30), fmt("YUYV", 64, 48, 5)};  // YUYV too slow for 30 fps
  cam->corrupt_frame = 3;
  V4l2Camera c(want(64, 48, 30), cam);
  CHECK(cam->set_fourcc == V4L2_PIX_FMT_MJPEG);
  for (int i = 0; i < 8; ++i) {
    FrameRead r = c.read();
    REQUIRE(r.status == FrameStatus::kFrame);
    CHECK(r.frame->seq == static_cast<std::uint64_t>(i));
    REQUIRE(r.frame->image.type() == CV_8UC3);
    const int frame = i < 3 ? i : i + 1;  // the camera's frame 3 was corrupt
    CHECK(std::abs(r.frame->image.at<cv::Vec3b>(20, 20)[0] - (16 + 10 * frame)) <= 3);
  }
  CHECK(c.decodeErrors() == 1);
}

TEST_CASE("v4l2 camera (injected device): device lost -> reopened with backoff, frame numbers go on") {
  auto cam = std::make_shared<FakeCamera>();
  cam->lose_after = 5;
  cam->reopen_failures = 3;
  V4l2CameraOptions o = want(64, 48, 30);
  o.reconnect_min_s = 0.001;
  o.reconnect_max_s = 0.004;
  V4l2Camera c(o, cam);
  for (int i = 0; i < 12; ++i) {
    FrameRead r = c.read();
    REQUIRE_MESSAGE(r.status == FrameStatus::kFrame, r.error);
    CHECK(r.frame->seq == static_cast<std::uint64_t>(i));
  }
  CHECK(c.reconnects() == 1);
  CHECK(cam->opens == 1 + 3 + 1);  // the first, three refused while unplugged, the one that worked
  CHECK(cam->streamons == 2);
  CHECK(cam->mapped == 4);  // the old buffers were unmapped

  // a device that never comes back: the read fails naming it once the give-up time has passed
  auto gone = std::make_shared<FakeCamera>();
  gone->lose_after = 2;
  gone->reopen_failures = 1 << 30;
  o.reconnect_give_up_s = 0.05;
  V4l2Camera g(o, gone);
  CHECK(g.read().status == FrameStatus::kFrame);
  CHECK(g.read().status == FrameStatus::kFrame);
  FrameRead r = g.read();
  CHECK(r.status == FrameStatus::kError);
  CHECK(r.error.find("/dev/video0: device lost") != std::string::npos);
  CHECK(r.error.find("no such device") != std::string::npos);
  CHECK(g.read().status == FrameStatus::kError);  // and stays so

  // a stop request ends a read that waits for the device
  auto gone2 = std::make_shared<FakeCamera>();
  gone2->lose_after = 1;
  gone2->reopen_failures = 3;  // the stop request comes with the third refused open
  std::atomic<bool> stop{false};
  gone2->stop_after_failures = &stop;
  o.reconnect_give_up_s = 0;  // would try for ever
  o.stop = &stop;
  V4l2Camera s(o, gone2);
  CHECK(s.read().status == FrameStatus::kFrame);
  CHECK(s.read().status == FrameStatus::kEnd);
  CHECK(s.reconnects() == 0);
}

TEST_CASE(
    "v4l2 camera: errors name the device (missing, busy, not capture, no usable format with the list)") {
  V4l2CameraOptions o = want(640, 480, 30);
  o.device = "/dev/video-safedrive-missing";
  CHECK(errorOf([&] { V4l2Camera c(o); }) == "/dev/video-safedrive-missing: no such device");
  o.device = "/dev/null";
  CHECK(errorOf([&] { V4l2Camera c(o); }) == "/dev/null: not a V4L2 capture device");
  const fs::path file = tempDir("v4l2") / "not_a_camera.bin";
  std::ofstream(file) << "hello";
  o.device = file.string();
  CHECK(errorOf([&] { V4l2Camera c(o); }) == file.string() + ": not a V4L2 capture device");

  o.device = "/dev/video9";
  auto busy = std::make_shared<FakeCamera>();
  busy->open_errno = EBUSY;
  CHECK(errorOf([&] { V4l2Camera c(o, busy); }).find("/dev/video9: device is busy") == 0);
  auto meta = std::make_shared<FakeCamera>();
  meta->capture_caps = false;
  CHECK(errorOf([&] { V4l2Camera c(o, meta); }).find("/dev/video9: not a V4L2 capture device") == 0);
  auto h264 = std::make_shared<FakeCamera>();
  h264->formats = {fmt("H264", 1920, 1080, 30), fmt("GREY", 640, 480, 60)};
  const std::string err = errorOf([&] { V4l2Camera c(o, h264); });
  CHECK(err.find("/dev/video9: no usable format for 640x480@30") == 0);
  CHECK(err.find("the device offers: H264 1920x1080@30, GREY 640x480@60") != std::string::npos);
}

TEST_CASE("safedrive devices: the cameras, or 'no cameras found'") {
  const fs::path empty = tempDir("devices");
  RunResult r = runSafedrive("devices --dev-dir " + empty.string());
  CHECK(r.exit_code == 0);
  CHECK(r.output.find("no cameras found") != std::string::npos);
  // a video* node that is no camera is listed as such
  std::ofstream(empty / "video3") << "x";
  r = runSafedrive("devices --dev-dir " + empty.string());
  CHECK(r.output.find((empty / "video3").string() + ": not a V4L2 capture device") != std::string::npos);
  CHECK(r.output.find("no cameras found") != std::string::npos);
  // the listing of an injected camera
  FakeCamera cam;
  const fs::path one = tempDir("devices_one");
  std::ofstream(one / "video0") << "";
  auto list = listV4l2Devices(cam, one.string());
  REQUIRE(list.size() == 1);
  CHECK(list[0].capture);
  CHECK(list[0].card == "Fake UVC Camera");
  REQUIRE(list[0].formats.size() == 2);
  CHECK(list[0].formats[0].text() == "YUYV 64x48@30");
}

TEST_CASE("v4l2 camera: 100 frames from a real device (opt-in: SAFEDRIVE_V4L2_DEVICE=/dev/videoN)" *
          doctest::skip(std::getenv("SAFEDRIVE_V4L2_DEVICE") == nullptr)) {
  V4l2CameraOptions o = want(640, 480, 30);
  o.device = std::getenv("SAFEDRIVE_V4L2_DEVICE");
  V4l2Camera c(o);
  MESSAGE(c.describe());
  Nanos first = 0, last = 0;
  for (int i = 0; i < 100; ++i) {
    FrameRead r = c.read();
    REQUIRE_MESSAGE(r.status == FrameStatus::kFrame, r.error);
    CHECK(r.frame->seq == static_cast<std::uint64_t>(i));
    CHECK(!r.frame->image.empty());
    if (i == 0) first = r.frame->t_media_ns;
    last = r.frame->t_media_ns;
  }
  MESSAGE("100 frames in " << nsToS(last - first) << " s of driver time");
}
