#pragma once
// Reading images with errors a user can act on.
#include <opencv2/core.hpp>
#include <string>

namespace sd {

/// Reads a colour image (BGR8). Throws std::runtime_error naming the file when it is missing, unreadable,
/// not an image (corrupt) or smaller than min_side pixels on a side.
cv::Mat loadImageOrThrow(const std::string& path, int min_side = 16);

/// As above, but returns an empty Mat and sets *why instead of throwing (for hot paths).
cv::Mat loadImage(const std::string& path, std::string* why, int min_side = 16);

/// Writes an image; throws naming the file when the folder is missing or the encoder fails.
void writeImageOrThrow(const std::string& path, const cv::Mat& image);

}  // namespace sd
