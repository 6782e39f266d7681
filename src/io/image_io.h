#pragma once
// Reading images with errors a user can act on.
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace sd {

/// The most pixels an image may have (width x height, 64 Mpx: a 5.6K 360-degree frame is 15 Mpx). Checked on
/// the header before decoding, so a small file that claims a huge picture never allocates it.
constexpr std::int64_t kMaxImagePixels = std::int64_t{64} << 20;

/// Width x height as the header of a JPEG, PNG, PPM/PGM/PBM or BMP file states it, without decoding; nullopt
/// when the bytes are none of these or the header is cut short. *format names the format found ("JPEG", ...).
std::optional<cv::Size> imageHeaderSize(const std::vector<unsigned char>& bytes,
                                        std::string* format = nullptr);

/// Reads a colour image (BGR8). Throws std::runtime_error naming the file when it is missing, unreadable,
/// not a JPEG, PNG, PPM/PGM/PBM or BMP image, corrupt, larger than kMaxImagePixels (by its header, before
/// decoding) or smaller than min_side pixels on a side.
cv::Mat loadImageOrThrow(const std::string& path, int min_side = 16);

/// As above, but returns an empty Mat and sets *why instead of throwing (for hot paths).
cv::Mat loadImage(const std::string& path, std::string* why, int min_side = 16);

/// Writes an image; throws naming the file when the folder is missing or the encoder fails.
void writeImageOrThrow(const std::string& path, const cv::Mat& image);

}  // namespace sd
