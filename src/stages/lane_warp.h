#pragma once
// Warping helpers shared by the lane projector and the overlay renderer: they warp only the part of the live
// frame that matters, and find where the database image lands without warping a full-size mask.
#include <opencv2/core.hpp>

namespace sd::lane_warp {

/// True when H (normalised) maps p in front of the camera (positive homogeneous w).
bool inFront(const cv::Matx33d& Hn, const cv::Point2d& p);
/// The live-image rectangle that src_box lands in under Hn, grown by margin and clipped to the live image;
/// the whole live image when the box crosses the horizon of Hn.
cv::Rect landingBox(const cv::Matx33d& Hn, const cv::Rect& src_box, cv::Size live_size, int margin);
/// Warps src by Hn into the box of dst_full (already allocated, live size); pixels outside the box are
/// untouched.
void warpRegion(const cv::Mat& src, const cv::Matx33d& Hn, const cv::Rect& box, cv::Mat& dst_full, int interp,
                int border);
/// CV_8U live-size mask, 255 where a live pixel comes from inside an image of src_size under Hn.
cv::Mat footprint(cv::Size src_size, const cv::Matx33d& Hn, cv::Size live_size);

}  // namespace sd::lane_warp
