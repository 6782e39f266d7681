#include "core/image_util.h"

#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace sd {

cv::Mat toGrey(const cv::Mat& image) {
  if (image.empty()) return {};
  cv::Mat grey;
  switch (image.channels()) {
    case 1:
      return image;
    case 3:
      cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
      return grey;
    case 4:
      cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
      return grey;
    default:
      return {};
  }
}

cv::Mat toGreyFloat(const cv::Mat& image) {
  const cv::Mat grey = toGrey(image);
  if (grey.empty()) return {};
  cv::Mat f;
  grey.convertTo(f, CV_32F);
  return f;
}

std::string formatNumber(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace sd
