#include "io/image_io.h"

#include <algorithm>
#include <cctype>
#include <climits>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <vector>

namespace sd {

namespace {

std::uint32_t be16(const std::vector<unsigned char>& b, std::size_t i) {
  return (std::uint32_t{b[i]} << 8) | b[i + 1];
}
std::uint32_t be32(const std::vector<unsigned char>& b, std::size_t i) {
  return (be16(b, i) << 16) | be16(b, i + 2);
}
std::int64_t le32(const std::vector<unsigned char>& b, std::size_t i) {
  const std::uint32_t u = std::uint32_t{b[i]} | (std::uint32_t{b[i + 1]} << 8) |
                          (std::uint32_t{b[i + 2]} << 16) | (std::uint32_t{b[i + 3]} << 24);
  return static_cast<std::int32_t>(u);
}

std::optional<cv::Size> size(std::int64_t w, std::int64_t h) {
  // Larger than an int can hold is still "too large", not "unreadable": clamp for the caller's message.
  const auto clampInt = [](std::int64_t v) { return static_cast<int>(std::min<std::int64_t>(v, INT32_MAX)); };
  return cv::Size(clampInt(w), clampInt(h));
}

// JPEG: the first start-of-frame marker (SOF0..SOF15 but DHT, JPG, DAC) before the scan.
std::optional<cv::Size> jpegSize(const std::vector<unsigned char>& b) {
  std::size_t i = 2;
  while (i + 1 < b.size()) {
    if (b[i] != 0xFF) return std::nullopt;
    const unsigned m = b[i + 1];
    if (m == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {  // markers without a length
      i += 2;
      continue;
    }
    if (m == 0xDA || m == 0xD9 || i + 3 >= b.size()) return std::nullopt;  // scan or end before any frame
    const std::uint32_t len = be16(b, i + 2);
    if (len < 2) return std::nullopt;
    if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
      if (len < 7 || i + 8 >= b.size()) return std::nullopt;
      return size(be16(b, i + 7), be16(b, i + 5));
    }
    i += 2 + len;
  }
  return std::nullopt;
}

// PBM/PGM/PPM (P1..P6): magic, then width and height as decimal numbers, white space and # comments between.
std::optional<cv::Size> pnmSize(const std::vector<unsigned char>& b) {
  std::size_t i = 2;
  std::int64_t v[2] = {0, 0};
  for (std::int64_t& out : v) {
    for (;;) {
      if (i >= b.size()) return std::nullopt;
      if (b[i] == '#') {
        while (i < b.size() && b[i] != '\n' && b[i] != '\r') ++i;
      } else if (std::isspace(b[i])) {
        ++i;
      } else {
        break;
      }
    }
    if (!std::isdigit(b[i])) return std::nullopt;
    while (i < b.size() && std::isdigit(b[i])) {
      out = out * 10 + (b[i++] - '0');
      if (out > INT32_MAX) return std::nullopt;
    }
  }
  return size(v[0], v[1]);
}

}  // namespace

std::optional<cv::Size> imageHeaderSize(const std::vector<unsigned char>& b, std::string* format) {
  auto named = [&](const char* f, std::optional<cv::Size> s) {
    if (format) *format = f;
    return s;
  };
  if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) return named("JPEG", jpegSize(b));
  static const unsigned char kPng[] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (b.size() >= 8 && std::equal(kPng, kPng + 8, b.begin())) {
    if (b.size() < 24 || !std::equal(b.begin() + 12, b.begin() + 16, "IHDR"))
      return named("PNG", std::nullopt);
    return named("PNG", size(be32(b, 16), be32(b, 20)));
  }
  if (b.size() >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') return named("PPM/PGM/PBM", pnmSize(b));
  if (b.size() >= 2 && b[0] == 'B' && b[1] == 'M') {
    if (b.size() < 26) return named("BMP", std::nullopt);
    const std::int64_t header = le32(b, 14);
    if (header == 12)
      return named("BMP", size(b[18] | (b[19] << 8), b[20] | (b[21] << 8)));  // OS/2 core header
    const std::int64_t h = le32(b, 22);                                       // negative: rows top-down
    return named("BMP", size(std::abs(le32(b, 18)), std::abs(h)));
  }
  return std::nullopt;
}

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
  // The pixel limit, from the header, before any decoder allocates the picture it claims.
  std::string format;
  const std::optional<cv::Size> claimed = imageHeaderSize(bytes, &format);
  if (format.empty()) return fail("not an image SafeDrive reads (JPEG, PNG, PPM/PGM/PBM or BMP)");
  if (!claimed) return fail("corrupt " + format + " (no readable size in its header)");
  if (static_cast<std::int64_t>(claimed->width) * claimed->height > kMaxImagePixels)
    return fail(format + " header claims " + std::to_string(claimed->width) + "x" +
                std::to_string(claimed->height) + " pixels, more than the limit of " +
                std::to_string(kMaxImagePixels) + " pixels");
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
