#include "sim/conditions.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "sim/rng.h"

namespace sd::sim {

namespace {

void glare(cv::Mat& f, const ConditionOptions& c) {
  const int W = f.cols, H = f.rows;
  // Bloom: light above a threshold spreads over its neighbourhood, as in a real lens.
  cv::Mat grey, bright;
  cv::cvtColor(f, grey, cv::COLOR_BGR2GRAY);
  cv::threshold(grey, bright, 200, 0, cv::THRESH_TOZERO);
  bright -= 200;
  cv::GaussianBlur(bright, bright, cv::Size(0, 0), std::max(1.0, W / 40.0));
  const double gx = c.glare_x * W, gy = c.glare_y * H, sigma = 0.35 * W;
  for (int y = 0; y < H; ++y) {
    auto* p = f.ptr<cv::Vec3f>(y);
    const float* b = bright.ptr<float>(y);
    for (int x = 0; x < W; ++x) {
      const double r2 = (x - gx) * (x - gx) + (y - gy) * (y - gy);
      const float veil = static_cast<float>(c.glare * (25 + 120 * std::exp(-r2 / (2 * sigma * sigma))));
      const float add = veil + static_cast<float>(c.glare * 2.0) * b[x];
      p[x] += cv::Vec3f(add * 0.95f, add, add);
    }
  }
}

void rain(cv::Mat& f, const ConditionOptions& c, std::uint64_t seed) {
  const cv::Scalar mean = cv::mean(f);
  f = f * (1 - 0.2 * c.rain) + mean * (0.2 * c.rain);
  cv::Mat streaks = cv::Mat::zeros(f.size(), CV_32F);
  Rng r(hashCombine(seed, hashName("rain")));
  const int n = static_cast<int>(c.rain * f.cols * f.rows / 800.0);
  const double scale = f.rows / 480.0;
  for (int k = 0; k < n; ++k) {
    const double x = r.uniform(0, f.cols), y = r.uniform(0, f.rows);
    const double len = r.uniform(8, 25) * scale, ang = (100 + r.uniform(-8, 8)) * 3.14159265358979 / 180.0;
    const cv::Point2d a(x, y), b(x + std::cos(ang) * len, y + std::sin(ang) * len);
    cv::line(streaks, a, b, cv::Scalar(r.uniform(40, 80)), 1, cv::LINE_AA);
  }
  cv::GaussianBlur(streaks, streaks, cv::Size(3, 3), 0);
  cv::Mat s3;
  cv::merge(std::vector<cv::Mat>{streaks, streaks, streaks}, s3);
  f += s3;
  cv::GaussianBlur(f, f, cv::Size(3, 3), 0.6 * c.rain + 0.1);
}

void zoomBlur(cv::Mat& f, double len_px) {
  const int K = std::max(3, static_cast<int>(std::ceil(len_px / 2)));
  const cv::Point2f ctr(f.cols / 2.0f, f.rows / 2.0f);
  const double rc = std::hypot(f.cols / 2.0, f.rows / 2.0);
  cv::Mat acc = cv::Mat::zeros(f.size(), f.type()), tmp;
  for (int k = 0; k < K; ++k) {
    const double s = 1.0 + (static_cast<double>(k) / (K - 1)) * len_px / rc;
    cv::Mat M = cv::getRotationMatrix2D(ctr, 0, s);
    cv::warpAffine(f, tmp, M, f.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    acc += tmp;
  }
  f = acc / K;
}

void noise(cv::Mat& f, double sigma, std::uint64_t seed) {
  const std::uint64_t s = hashCombine(seed, hashName("noise"));
  for (int y = 0; y < f.rows; ++y) {
    auto* p = f.ptr<cv::Vec3f>(y);
    for (int x = 0; x < f.cols; ++x) {
      const std::uint64_t h = hashCombine(s, static_cast<std::uint64_t>(y), static_cast<std::uint64_t>(x));
      std::uint64_t g = h;
      for (int k = 0; k < 3; ++k) {
        // Sum of four uniforms: close to a normal distribution, and cheap.
        double sum = 0;
        for (int j = 0; j < 4; ++j) {
          g = mix64(g + 0x9e3779b97f4a7c15ULL);
          sum += unitFromHash(g);
        }
        p[x][k] += static_cast<float>(sigma * (sum - 2.0) * 1.7320508075688772);
      }
    }
  }
}

}  // namespace

void applyCameraEffects(cv::Mat& bgr, const ConditionOptions& c, std::uint64_t seed) {
  const bool any = c.glare > 0 || c.rain > 0 || c.motion_blur_px > 0 || c.noise_sigma > 0;
  if (any) {
    cv::Mat f;
    bgr.convertTo(f, CV_32FC3);
    if (c.glare > 0) glare(f, c);
    if (c.rain > 0) rain(f, c, seed);
    if (c.motion_blur_px > 0) zoomBlur(f, c.motion_blur_px);
    if (c.noise_sigma > 0) noise(f, c.noise_sigma, seed);
    f.convertTo(bgr, CV_8UC3);
  }
  if (c.jpeg_quality > 0) {
    std::vector<uchar> buf;
    cv::imencode(".jpg", bgr, buf, {cv::IMWRITE_JPEG_QUALITY, c.jpeg_quality});
    bgr = cv::imdecode(buf, cv::IMREAD_COLOR);
  }
}

cv::Mat paintRoadBlack(const cv::Mat& dashcam_bgr) {
  cv::Mat out = dashcam_bgr.clone();
  const int w = out.cols, h = out.rows;
  const std::vector<cv::Point> road = {{int(0.08 * w), h},
                                       {w, h},
                                       {w, int(0.92 * h)},
                                       {int(0.59 * w), int(0.6 * h)},
                                       {int(0.44 * w), int(0.6 * h)}};
  cv::fillPoly(out, std::vector<std::vector<cv::Point>>{road}, cv::Scalar::all(0));
  return out;
}

}  // namespace sd::sim
