#pragma once
// Small image and text helpers shared by the stages.
#include <opencv2/core.hpp>
#include <string>

namespace sd {

/// Single-channel copy (or view) of a 1, 3 (BGR) or 4 (BGRA) channel image, same depth; empty otherwise.
cv::Mat toGrey(const cv::Mat& image);

/// Single-channel CV_32F copy of a 1, 3 or 4 channel image (grey levels unchanged); empty otherwise.
cv::Mat toGreyFloat(const cv::Mat& image);

/// A number for a message, as printf's %g.
std::string formatNumber(double v);

}  // namespace sd
