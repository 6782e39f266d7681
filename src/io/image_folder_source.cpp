#include "io/image_folder_source.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "io/csv.h"
#include "io/video_frame_source.h"

namespace fs = std::filesystem;

namespace sd {

namespace {

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const char* kExts[] = {".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff", ".webp"};
  return std::any_of(std::begin(kExts), std::end(kExts), [&](const char* e) { return ext == e; });
}

}  // namespace

ImageFolderSource::ImageFolderSource(const std::string& folder, const std::string& times_csv)
    : folder_(folder), times_path_(times_csv) {
  std::error_code ec;
  if (!fs::is_directory(folder_, ec)) throw std::runtime_error(folder_ + ": no such image folder");
  if (times_path_.empty()) throw std::runtime_error(folder_ + ": an image folder needs a time stamps CSV");
  CsvReader csv(times_path_);
  if (auto c_file = csv.findColumn("file")) {
    const int c_t = csv.column("t_s");
    while (csv.next()) {
      const std::string& name = csv.text(*c_file);
      if (name.empty()) throw CsvError(csv.where(*c_file) + ": empty file name");
      const double t = csv.number(c_t);
      if (!times_s_.empty() && !(t > times_s_.back())) {
        char buf[120];
        std::snprintf(buf, sizeof buf, ": t_s %.6f does not increase (previous row %.6f)", t,
                      times_s_.back());
        throw CsvError(csv.where(c_t) + buf);
      }
      const fs::path p = fs::path(name).is_absolute() ? fs::path(name) : fs::path(folder_) / name;
      if (!fs::is_regular_file(p, ec))
        throw CsvError(csv.where(*c_file) + ": no such image file " + p.string());
      files_.push_back(p.string());
      times_s_.push_back(t);
    }
    if (files_.empty()) throw CsvError(times_path_ + ": no frame rows after the header");
  } else if (csv.findColumn("frame_index")) {
    times_s_ = readFrameTimesCsv(times_path_);
    for (const auto& e : fs::directory_iterator(folder_)) {
      if (e.is_regular_file() && isImageFile(e.path())) files_.push_back(e.path().string());
    }
    std::sort(files_.begin(), files_.end());
    if (files_.size() != times_s_.size()) {
      throw std::runtime_error(times_path_ + ": " + std::to_string(times_s_.size()) +
                               " frame rows, but the folder " + folder_ + " has " +
                               std::to_string(files_.size()) + " images");
    }
  } else {
    throw CsvError(times_path_ + ":1: needs columns 'file,t_s' or 'frame_index,pts_time_s'");
  }
}

std::string ImageFolderSource::describe() const {
  return "image folder " + folder_ + " (" + std::to_string(files_.size()) + " images, times from " +
         times_path_ + ")";
}

FrameRead ImageFolderSource::read() {
  if (failed_) return FrameRead::fail(error_);
  if (next_ >= files_.size()) return FrameRead::end();
  const std::string& file = files_[next_];
  cv::Mat img;
  try {
    img = cv::imread(file, cv::IMREAD_COLOR);  // always 8-bit BGR
  } catch (const cv::Exception& e) {
    error_ = file + ": cannot decode image: " + e.msg;
  }
  if (img.empty() && error_.empty()) error_ = file + ": cannot decode image";
  if (!error_.empty()) {
    failed_ = true;
    return FrameRead::fail(error_);
  }
  auto f = std::make_shared<Frame>();
  f->seq = next_;
  f->t_capture_ns = steadyNowNs();
  f->t_media_ns = sToNs(times_s_[next_]);
  f->image = std::move(img);
  ++next_;
  return FrameRead::ok(std::move(f));
}

}  // namespace sd
