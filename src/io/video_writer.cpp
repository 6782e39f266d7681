#include "io/video_writer.h"

#include <filesystem>
#include <stdexcept>

namespace sd {

VideoWriter::VideoWriter(const std::string& path, double fps, cv::Size size,
                         const std::vector<std::string>& fourccs)
    : path_(path), size_(size) {
  if (size.width <= 0 || size.height <= 0) throw std::runtime_error(path_ + ": video size must be positive");
  if (!(fps > 0)) throw std::runtime_error(path_ + ": video frame rate must be positive");
  const auto parent = std::filesystem::path(path_).parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) {
    throw std::runtime_error(path_ + ": cannot write video, no such folder " + parent.string());
  }
  std::string tried;
  for (const auto& cc : fourccs) {
    if (cc.size() != 4) throw std::runtime_error(path_ + ": codec '" + cc + "' is not a four-character code");
    tried += (tried.empty() ? "" : ", ") + cc;
    try {
      if (writer_.open(path_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc(cc[0], cc[1], cc[2], cc[3]), fps, size_,
                       true)) {
        fourcc_ = cc;
        return;
      }
    } catch (const cv::Exception&) {
      // try the next codec
    }
  }
  std::filesystem::remove(path_, ec);  // a failed open may leave an empty file behind
  throw std::runtime_error(path_ + ": cannot open a video writer (FFMPEG backend) with codec " + tried);
}

VideoWriter::~VideoWriter() { close(); }

bool VideoWriter::write(const cv::Mat& bgr) {
  if (!writer_.isOpened()) {
    error_ = path_ + ": writer is closed";
    return false;
  }
  if (bgr.type() != CV_8UC3 || bgr.size() != size_) {
    error_ = path_ + ": frame " + std::to_string(frames_) + " is " + std::to_string(bgr.cols) + "x" +
             std::to_string(bgr.rows) + " type " + std::to_string(bgr.type()) + ", the video is " +
             std::to_string(size_.width) + "x" + std::to_string(size_.height) + " BGR8";
    return false;
  }
  try {
    writer_.write(bgr);
  } catch (const cv::Exception& e) {
    error_ = path_ + ": writing frame " + std::to_string(frames_) + " failed: " + e.msg;
    return false;
  }
  ++frames_;
  return true;
}

void VideoWriter::close() {
  try {
    if (writer_.isOpened()) writer_.release();
  } catch (const cv::Exception& e) {
    error_ = path_ + ": closing failed: " + e.msg;
  }
}

}  // namespace sd
