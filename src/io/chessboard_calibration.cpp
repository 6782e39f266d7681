#include "io/chessboard_calibration.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "io/image_io.h"

namespace sd {

namespace fs = std::filesystem;

std::string ChessboardOptions::check() const {
  if (pattern.width < 2 || pattern.height < 2) return "pattern: at least 2x2 inner corners";
  if (!(square_m > 0)) return "square_m: must be positive";
  if (min_views < 1) return "min_views: at least 1";
  return {};
}

cv::Size parseChessboardPattern(const std::string& text) {
  const auto x = text.find_first_of("xX");
  int w = 0, h = 0;
  try {
    if (x == std::string::npos) throw std::invalid_argument("no x");
    std::size_t n1 = 0, n2 = 0;
    w = std::stoi(text.substr(0, x), &n1);
    h = std::stoi(text.substr(x + 1), &n2);
    if (n1 != x || n2 != text.size() - x - 1) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    throw std::invalid_argument("'" + text + "' is not COLSxROWS of inner corners (e.g. 9x6)");
  }
  if (w < 2 || h < 2) throw std::invalid_argument("'" + text + "': at least 2x2 inner corners");
  return {w, h};
}

std::vector<cv::Point2f> findChessboard(const cv::Mat& image, cv::Size pattern) {
  cv::Mat grey;
  if (image.channels() == 3)
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else
    grey = image;
  std::vector<cv::Point2f> corners;
  const bool found = cv::findChessboardCorners(
      grey, pattern, corners,
      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
  if (!found) return {};
  cv::cornerSubPix(grey, corners, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  return corners;
}

CalibrationResult calibrateChessboardDir(const std::string& dir, const ChessboardOptions& options,
                                         const std::vector<std::string>& exclude) {
  if (std::string err = options.check(); !err.empty()) throw std::invalid_argument("chessboard: " + err);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw std::runtime_error(dir + ": no such folder");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (!e.is_regular_file() ||
        (ext != ".jpg" && ext != ".jpeg" && ext != ".png" && ext != ".bmp" && ext != ".ppm"))
      continue;
    if (std::find(exclude.begin(), exclude.end(), e.path().filename().string()) != exclude.end()) continue;
    files.push_back(e.path());
  }
  if (ec) throw std::runtime_error(dir + ": cannot list the folder: " + ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error(dir + ": no image (.jpg, .png, .bmp, .ppm) in the folder");

  CalibrationResult r;
  // Every image is read first: the calibration is for the size most of them have; an image of another size
  // (the Udacity set has two of 1281x721 among 1280x720) is skipped, and said so.
  std::vector<std::pair<fs::path, cv::Mat>> images;
  std::map<std::pair<int, int>, int> sizes;
  for (const fs::path& f : files) {
    std::string why;
    cv::Mat img = loadImage(f.string(), &why);
    if (img.empty()) {
      r.skipped.push_back(f.string());
      r.messages.push_back(why);
      continue;
    }
    ++sizes[{img.cols, img.rows}];
    images.emplace_back(f, std::move(img));
  }
  if (images.empty()) throw std::runtime_error(dir + ": no readable image (" + r.messages.front() + ")");
  const auto modal = std::max_element(sizes.begin(), sizes.end(),
                                      [](const auto& x, const auto& y) { return x.second < y.second; });
  const cv::Size size(modal->first.first, modal->first.second);
  std::vector<std::vector<cv::Point2f>> image_points;
  for (const auto& [f, img] : images) {
    if (img.size() != size) {
      r.skipped.push_back(f.string());
      r.messages.push_back(f.string() + ": " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                           ", most images are " + std::to_string(size.width) + "x" +
                           std::to_string(size.height));
      continue;
    }
    std::vector<cv::Point2f> c = findChessboard(img, options.pattern);
    if (c.empty()) {
      r.skipped.push_back(f.string());
      r.messages.push_back(f.string() + ": the whole " + std::to_string(options.pattern.width) + "x" +
                           std::to_string(options.pattern.height) + " board was not found");
      continue;
    }
    r.used.push_back(f.string());
    image_points.push_back(std::move(c));
  }
  if (static_cast<int>(r.used.size()) < options.min_views)
    throw std::runtime_error(dir + ": the " + std::to_string(options.pattern.width) + "x" +
                             std::to_string(options.pattern.height) + " chessboard was found in " +
                             std::to_string(r.used.size()) + " of " + std::to_string(files.size()) +
                             " images; at least " + std::to_string(options.min_views) + " are needed");
  CalibrationResult fit = calibrateFromCorners(image_points, size, options);
  fit.used = std::move(r.used);
  fit.skipped = std::move(r.skipped);
  fit.messages = std::move(r.messages);
  fit.corners = std::move(image_points);
  if (std::string err = fit.intrinsics.check(); !err.empty())
    throw std::runtime_error(dir + ": calibration failed: " + err);
  return fit;
}

CalibrationResult calibrateFromCorners(const std::vector<std::vector<cv::Point2f>>& image_points,
                                       cv::Size size, const ChessboardOptions& options) {
  if (image_points.empty()) throw std::invalid_argument("calibrateFromCorners: no view");
  CalibrationResult r;
  std::vector<cv::Point3f> board;
  for (int y = 0; y < options.pattern.height; ++y)
    for (int x = 0; x < options.pattern.width; ++x)
      board.emplace_back(static_cast<float>(x * options.square_m), static_cast<float>(y * options.square_m),
                         0.f);
  std::vector<std::vector<cv::Point3f>> object_points(image_points.size(), board);
  cv::Mat K, D, std_in, std_ex, per_view;
  std::vector<cv::Mat> rvecs, tvecs;
  r.rms_px =
      cv::calibrateCamera(object_points, image_points, size, K, D, rvecs, tvecs, std_in, std_ex, per_view);
  per_view.convertTo(per_view, CV_64F);
  r.per_view_rms_px.assign(per_view.begin<double>(), per_view.end<double>());
  CameraIntrinsics& c = r.intrinsics;
  c.width = size.width;
  c.height = size.height;
  c.fx = K.at<double>(0, 0);
  c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2);
  c.cy = K.at<double>(1, 2);
  D = D.reshape(1, 1);
  c.dist.assign(D.begin<double>(), D.end<double>());
  return r;
}

void writeCalibration(const std::string& path, const CalibrationResult& r) {
  cv::FileStorage fs;
  try {
    fs.open(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot write the calibration: " + e.what());
  }
  if (!fs.isOpened()) throw std::runtime_error(path + ": cannot write the calibration");
  const CameraIntrinsics& c = r.intrinsics;
  fs << "image_width" << c.width << "image_height" << c.height;
  fs << "camera_matrix" << cv::Mat(c.K());
  fs << "distortion_coefficients"
     << cv::Mat(1, static_cast<int>(c.dist.size()), CV_64F, const_cast<double*>(c.dist.data()));
  fs << "rms_reprojection_error_px" << r.rms_px;
  fs << "images_used" << static_cast<int>(r.used.size());
  fs << "images_skipped" << static_cast<int>(r.skipped.size());
  fs.release();
}

double lineResidualRms(const std::vector<cv::Point2f>& pts) {
  if (pts.size() < 3) return 0;
  double mx = 0, my = 0;
  for (const auto& p : pts) {
    mx += p.x;
    my += p.y;
  }
  mx /= static_cast<double>(pts.size());
  my /= static_cast<double>(pts.size());
  double sxx = 0, syy = 0, sxy = 0;
  for (const auto& p : pts) {
    const double dx = p.x - mx, dy = p.y - my;
    sxx += dx * dx;
    syy += dy * dy;
    sxy += dx * dy;
  }
  // the smaller eigenvalue of the scatter matrix is the sum of squared perpendicular residuals
  const double tr = sxx + syy, det = sxx * syy - sxy * sxy;
  const double lmin = 0.5 * tr - std::sqrt(std::max(0.0, 0.25 * tr * tr - det));
  return std::sqrt(std::max(0.0, lmin) / static_cast<double>(pts.size()));
}

double chessboardLineStraightness(const std::vector<cv::Point2f>& corners, cv::Size pattern) {
  if (static_cast<int>(corners.size()) != pattern.area()) return 0;
  double sum = 0;
  for (int y = 0; y < pattern.height; ++y) {
    std::vector<cv::Point2f> row(corners.begin() + y * pattern.width,
                                 corners.begin() + (y + 1) * pattern.width);
    sum += lineResidualRms(row);
  }
  for (int x = 0; x < pattern.width; ++x) {
    std::vector<cv::Point2f> col;
    for (int y = 0; y < pattern.height; ++y)
      col.push_back(corners[static_cast<std::size_t>(y * pattern.width + x)]);
    sum += lineResidualRms(col);
  }
  return sum / (pattern.height + pattern.width);
}

}  // namespace sd
