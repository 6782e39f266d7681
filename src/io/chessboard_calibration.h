#pragma once
// Camera calibration from photos of a chessboard (OpenCV findChessboardCorners + cornerSubPix +
// calibrateCamera), and the calibration YAML that CameraIntrinsics::loadCalibration reads.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera.h"

namespace sd {

struct ChessboardOptions {
  cv::Size pattern{9, 6};  ///< inner corners per row x per column ("9x6")
  double square_m = 1.0;  ///< side of a square (the intrinsics do not depend on it; extrinsics scale with it)
  int min_views = 3;      ///< fewer images with the whole board found is an error

  std::string check() const;  ///< empty when usable, else what is wrong
};

/// "9x6" -> {9, 6}. Throws std::invalid_argument naming the text.
cv::Size parseChessboardPattern(const std::string& text);

struct ImageCorners {
  std::string path;
  bool found = false;
  std::vector<cv::Point2f> corners;  ///< sub-pixel corners, row by row (pattern.width per row), when found
};

/// The corners of the board in one image (grey or BGR); empty when the whole board is not found.
std::vector<cv::Point2f> findChessboard(const cv::Mat& image, cv::Size pattern);

struct CalibrationResult {
  CameraIntrinsics intrinsics;          ///< at the images' size, with distortion k1 k2 p1 p2 k3
  double rms_px = 0;                    ///< calibrateCamera's RMS reprojection error over all corners
  std::vector<double> per_view_rms_px;  ///< per used image, in the order of `used`
  std::vector<std::string> used;        ///< images whose board was found
  std::vector<std::string> skipped;     ///< images without the whole board (or unreadable: see messages)
  std::vector<std::string> messages;    ///< why each skipped image was skipped
  std::vector<std::vector<cv::Point2f>> corners;  ///< the board's corners in each used image
};

/// calibrateCamera on corners already found (one vector per view, pattern.area() corners each) in images of
/// `size`; `used`, `skipped`, `messages` and `corners` stay empty.
CalibrationResult calibrateFromCorners(const std::vector<std::vector<cv::Point2f>>& image_points,
                                       cv::Size size, const ChessboardOptions& options);

/// Calibrates from every .jpg/.jpeg/.png/.bmp/.ppm in `dir` (sorted by name), skipping `exclude` (file
/// names). The calibration is for the size most images have; images of another size are skipped (and said
/// so). Throws std::runtime_error naming the folder when it is missing, has no readable image, or fewer than
/// min_views images show the whole board.
CalibrationResult calibrateChessboardDir(const std::string& dir, const ChessboardOptions& options,
                                         const std::vector<std::string>& exclude = {});

/// Writes image_width, image_height, camera_matrix, distortion_coefficients (what loadCalibration reads) and
/// the RMS and the images used, as an OpenCV YAML file. Throws naming the file when it cannot be written.
void writeCalibration(const std::string& path, const CalibrationResult& r);

/// RMS distance (pixels) of points from their total-least-squares line: 0 for points on one straight line.
double lineResidualRms(const std::vector<cv::Point2f>& pts);
/// The mean of lineResidualRms over the rows and the columns of a board's corners (each is straight on the
/// board, so in a distortion-free image too).
double chessboardLineStraightness(const std::vector<cv::Point2f>& corners, cv::Size pattern);

}  // namespace sd
