#pragma once
// Writes the overlay video (mp4) with cv::VideoWriter on the FFMPEG backend. Opening tries the codecs in
// order (H.264 'avc1' first, then MPEG-4 part 2 'mp4v', which every FFMPEG build has) and throws naming the
// file and every codec tried when none opens. write() never throws.
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

namespace sd {

class VideoWriter {
 public:
  VideoWriter(const std::string& path, double fps, cv::Size size,
              const std::vector<std::string>& fourccs = {"avc1", "mp4v"});
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  /// Appends one BGR8 frame of the size given at opening; false (see error()) otherwise.
  bool write(const cv::Mat& bgr);
  /// Finishes the file (also done by the destructor).
  void close();

  const std::string& fourcc() const { return fourcc_; }  ///< the codec that opened
  int framesWritten() const { return frames_; }
  const std::string& error() const { return error_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  cv::Size size_;
  cv::VideoWriter writer_;
  std::string fourcc_;
  std::string error_;
  int frames_ = 0;
};

}  // namespace sd
