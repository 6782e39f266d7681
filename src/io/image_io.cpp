#include "io/image_io.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <vector>

namespace sd {

cv::Mat loadImage(const std::string& path, std::string* why, int min_side) {
  auto fail = [&](const std::string& msg) {
    if (why) *why = path + ": " + msg;
    return cv::Mat();
  };
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return fail("no such file");
  if (std::filesystem::is_directory(path, ec)) return fail("is a folder, not an image");
  std::ifstream f(path, std::ios::binary);
  if (!f) return fail("cannot open for reading");
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(f)),
                                         std::istreambuf_iterator<char>());
  // libjpeg only warns about a truncated file and OpenCV then returns a half-grey picture: refuse it.
  // Some writers append metadata after the end-of-image marker, so look for it near the end.
  if (bytes.size() >= 2 && bytes[0] == 0xFF && bytes[1] == 0xD8) {
    bool has_eoi = false;
    const size_t from = bytes.size() > 4096 ? bytes.size() - 4096 : 2;
    for (size_t i = bytes.size() - 1; i > from && !has_eoi; --i)
      has_eoi = bytes[i - 1] == 0xFF && bytes[i] == 0xD9;
    if (!has_eoi) return fail("truncated or corrupt JPEG (no end-of-image marker)");
  }
  cv::Mat img;
  try {
    img = cv::imdecode(bytes, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return fail(std::string("cannot decode image: ") + e.what());
  }
  if (img.empty()) return fail("cannot decode image (corrupt or not an image format OpenCV reads)");
  if (img.cols < min_side || img.rows < min_side)
    return fail("image is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) + ", smaller than " +
                std::to_string(min_side) + "x" + std::to_string(min_side));
  return img;
}

cv::Mat loadImageOrThrow(const std::string& path, int min_side) {
  std::string why;
  cv::Mat img = loadImage(path, &why, min_side);
  if (img.empty()) throw std::runtime_error(why);
  return img;
}

void writeImageOrThrow(const std::string& path, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot write image: " + e.what());
  }
  if (!ok) throw std::runtime_error(path + ": cannot write image (does the folder exist?)");
}

}  // namespace sd
