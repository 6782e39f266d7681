#include "io/video_frame_source.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "io/csv.h"

namespace sd {

std::vector<double> readFrameTimesCsv(const std::string& path) {
  CsvReader csv(path);
  const int c_index = csv.column("frame_index");
  const int c_time = csv.column("pts_time_s");
  std::vector<double> times;
  while (csv.next()) {
    const std::int64_t idx = csv.integer(c_index);
    if (idx != static_cast<std::int64_t>(times.size())) {
      throw CsvError(csv.where(c_index) + ": frame_index " + std::to_string(idx) + " where " +
                     std::to_string(times.size()) + " was expected (rows must run 0, 1, 2, ...)");
    }
    const double t = csv.number(c_time);
    if (!times.empty() && !(t > times.back())) {
      char buf[160];
      std::snprintf(buf, sizeof buf, ": pts_time_s %.6f does not increase (previous row %.6f)", t,
                    times.back());
      throw CsvError(csv.where(c_time) + buf);
    }
    times.push_back(t);
  }
  if (times.empty()) throw CsvError(path + ": no frame rows after the header");
  return times;
}

VideoFrameSource::VideoFrameSource(const std::string& video_path, const std::string& frame_times_csv)
    : path_(video_path), times_path_(frame_times_csv) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path_, ec)) throw std::runtime_error(path_ + ": no such video file");
  if (!times_path_.empty()) times_s_ = readFrameTimesCsv(times_path_);
  try {
    cap_.open(path_, cv::CAP_FFMPEG);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path_ + ": cannot open video (FFMPEG backend): " + e.msg);
  }
  if (!cap_.isOpened()) throw std::runtime_error(path_ + ": cannot open video (FFMPEG backend)");
  // OpenCV 4.6 gives up a grab after a fixed number of consecutive packets of other streams (the
  // OPENCV_FFMPEG_READ_ATTEMPTS knob came later). GoPro files carry 745 'fdsc' packets stamped 0 that the mov
  // demuxer serves in one block once the video passes 1 s, so decoding stopped at frame 29 of
  // max-heromode.mp4. A seek to frame 0 re-positions every stream by time stamp, which puts those packets
  // behind the reader; the frames and time stamps are unchanged (the tests compare both).
  try {
    cap_.set(cv::CAP_PROP_POS_FRAMES, 0);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path_ + ": cannot rewind video (FFMPEG backend): " + e.msg);
  }
  container_count_ = static_cast<std::int64_t>(std::llround(cap_.get(cv::CAP_PROP_FRAME_COUNT)));
  fps_ = cap_.get(cv::CAP_PROP_FPS);
  size_ = {static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_WIDTH)),
           static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_HEIGHT))};
  if (!times_s_.empty() && container_count_ > 0 &&
      container_count_ != static_cast<std::int64_t>(times_s_.size())) {
    throw std::runtime_error(times_path_ + ": " + std::to_string(times_s_.size()) +
                             " frame rows, but the video " + path_ + " has " +
                             std::to_string(container_count_) + " frames");
  }
}

std::optional<std::int64_t> VideoFrameSource::frameCount() const {
  if (!times_s_.empty()) return static_cast<std::int64_t>(times_s_.size());
  if (container_count_ > 0) return container_count_;
  return std::nullopt;
}

std::optional<double> VideoFrameSource::frameRate() const {
  if (auto r = frameRateFromTimes(times_s_)) return r;
  if (fps_ > 0) return fps_;
  return std::nullopt;
}

std::string VideoFrameSource::describe() const {
  char buf[96];
  std::snprintf(buf, sizeof buf, " (%dx%d, %.3f fps, ", size_.width, size_.height, fps_);
  std::string s = "video " + path_ + buf;
  if (auto n = frameCount()) s += std::to_string(*n) + " frames, ";
  s += times_s_.empty() ? std::string("container time stamps)") : "times from " + times_path_ + ")";
  return s;
}

FrameRead VideoFrameSource::failOnce(std::string why) {
  done_ = true;
  final_ = FrameRead::fail(std::move(why));
  return final_;
}

FrameRead VideoFrameSource::read() {
  if (done_) return final_;
  cv::Mat img;
  bool got = false;
  try {
    got = cap_.read(img);
  } catch (const cv::Exception& e) {
    return failOnce(path_ + ": decoding frame " + std::to_string(seq_) + " failed: " + e.msg);
  }
  const Nanos t_capture = steadyNowNs();
  if (!got || img.empty()) {
    // Empty or unusable input is an error, never an empty success.
    if (seq_ == 0) return failOnce(path_ + ": no frame could be decoded (empty or unsupported video)");
    if (!times_s_.empty() && seq_ != times_s_.size()) {
      return failOnce(path_ + ": the video ended after " + std::to_string(seq_) + " frames, but " +
                      times_path_ + " has " + std::to_string(times_s_.size()) + " frame rows");
    }
    done_ = true;
    final_ = FrameRead::end();
    return final_;
  }
  Nanos t_media = 0;
  if (!times_s_.empty()) {
    if (seq_ >= times_s_.size()) {
      return failOnce(path_ + ": the video has more frames than the " + std::to_string(times_s_.size()) +
                      " frame rows of " + times_path_);
    }
    t_media = sToNs(times_s_[seq_]);
  } else {
    t_media = msToNs(cap_.get(cv::CAP_PROP_POS_MSEC));
    // OpenCV reports 0 for the frames the decoder hands out after the last packet (B-frame delay at the
    // end of an x264 file): continue at the nominal rate and count the estimate.
    if (seq_ > 0 && t_media <= last_media_ns_) {
      if (!(fps_ > 0)) {
        return failOnce(path_ + ": container time stamp of frame " + std::to_string(seq_) +
                        " does not increase and the frame rate is unknown; give a frame times CSV");
      }
      t_media = last_media_ns_ + sToNs(1.0 / fps_);
      ++estimated_;
    }
  }
  last_media_ns_ = t_media;
  try {
    if (img.type() == CV_8UC1) {
      cv::cvtColor(img, img, cv::COLOR_GRAY2BGR);
    } else if (img.type() == CV_8UC4) {
      cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
    } else if (img.type() != CV_8UC3) {
      return failOnce(path_ + ": frame " + std::to_string(seq_) + " is not 8-bit BGR");
    }
  } catch (const cv::Exception& e) {
    return failOnce(path_ + ": converting frame " + std::to_string(seq_) + " failed: " + e.msg);
  }
  auto f = std::make_shared<Frame>();
  f->seq = seq_++;
  f->t_capture_ns = t_capture;
  f->t_media_ns = t_media;
  f->image = std::move(img);
  return FrameRead::ok(std::move(f));
}

}  // namespace sd
