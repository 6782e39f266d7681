#pragma once
// Homography algebra on 3x3 double matrices (cv::Matx33d), row-major, mapping x_to ~ H * x_from.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

/// H scaled so that H(2,2) == 1 (unchanged when H(2,2) is ~0).
cv::Matx33d normalizeH(const cv::Matx33d& H);
/// The same homography (up to sign) scaled so that `p` maps with a positive third coordinate: the points on
/// p's side of the line that H maps to infinity then have w > 0, the others w < 0. normalizeH() can flip that
/// sign (H(2,2) < 0 when the image's corner lies beyond the road's horizon), so a test of "in front of the
/// camera" by w > 0 needs this orientation, from a point known to be on the road.
cv::Matx33d orientH(const cv::Matx33d& H, const cv::Point2d& p);
/// Applies H to one point.
cv::Point2d applyH(const cv::Matx33d& H, const cv::Point2d& p);
/// True when every element is finite and the matrix is invertible.
bool isUsableH(const cv::Matx33d& H);
/// The homography for images resized by (sx, sy): H' = S * H * S^-1, for H expressed at the original size.
/// Pixel centres follow OpenCV's resize convention (x' = (x + 0.5) * s - 0.5).
cv::Matx33d rescaleH(const cv::Matx33d& H, double sx, double sy);
/// Mean distance in pixels between the four image corners mapped by H and by H_true.
double meanCornerError(const cv::Matx33d& H, const cv::Matx33d& H_true, cv::Size size);
/// Largest element-wise difference of normalised H from the identity.
double maxDeviationFromIdentity(const cv::Matx33d& H);
/// Row-major list of the nine elements.
std::vector<double> toRowMajor(const cv::Matx33d& H);
/// Reads a 3x3 homography from a text file of nine numbers (the Oxford format). Throws naming the file.
cv::Matx33d loadHomographyText(const std::string& path);

}  // namespace sd
