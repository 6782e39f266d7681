#include "core/homography.h"

#include <cmath>
#include <fstream>
#include <stdexcept>

namespace sd {

cv::Matx33d normalizeH(const cv::Matx33d& H) {
  if (std::abs(H(2, 2)) < 1e-15) return H;
  return H * (1.0 / H(2, 2));
}

cv::Matx33d orientH(const cv::Matx33d& H, const cv::Point2d& p) {
  const cv::Matx33d N = normalizeH(H);
  const double w = N(2, 0) * p.x + N(2, 1) * p.y + N(2, 2);
  return w < 0 ? N * -1.0 : N;
}

cv::Point2d applyH(const cv::Matx33d& H, const cv::Point2d& p) {
  const double x = H(0, 0) * p.x + H(0, 1) * p.y + H(0, 2);
  const double y = H(1, 0) * p.x + H(1, 1) * p.y + H(1, 2);
  const double w = H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2);
  return {x / w, y / w};
}

bool isUsableH(const cv::Matx33d& H) {
  for (int i = 0; i < 9; ++i)
    if (!std::isfinite(H.val[i])) return false;
  const double d = cv::determinant(normalizeH(H));
  return std::isfinite(d) && std::abs(d) > 1e-9;
}

cv::Matx33d rescaleH(const cv::Matx33d& H, double sx, double sy) {
  const cv::Matx33d S(sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5, 0, 0, 1);
  return normalizeH(S * H * S.inv());
}

double meanCornerError(const cv::Matx33d& H, const cv::Matx33d& H_true, cv::Size size) {
  const cv::Point2d corners[4] = {
      {0, 0}, {size.width - 1.0, 0}, {size.width - 1.0, size.height - 1.0}, {0, size.height - 1.0}};
  double sum = 0;
  for (const auto& c : corners) {
    const cv::Point2d a = applyH(H, c), b = applyH(H_true, c);
    sum += std::hypot(a.x - b.x, a.y - b.y);
  }
  return sum / 4.0;
}

double maxDeviationFromIdentity(const cv::Matx33d& H) {
  const cv::Matx33d N = normalizeH(H);
  double m = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m = std::max(m, std::abs(N(i, j) - (i == j ? 1.0 : 0.0)));
  return m;
}

std::vector<double> toRowMajor(const cv::Matx33d& H) { return std::vector<double>(H.val, H.val + 9); }

cv::Matx33d loadHomographyText(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open homography file");
  cv::Matx33d H;
  for (int i = 0; i < 9; ++i)
    if (!(in >> H.val[i])) throw std::runtime_error(path + ": expected 9 numbers (3 rows of 3)");
  return H;
}

}  // namespace sd
