// Scoring of lane pixels against polyline truth (sd::scoreAgainstPolylines), on cases whose answer is known
// by construction.
#include <doctest/doctest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/lane_metrics.h"

using namespace sd;

namespace {
PolylineTruth horizontalLine(double y, double x0, double x1) {
  PolylineTruth t;
  t.size = {200, 100};
  t.lines.push_back({{{x0, y}, {x1, y}}, "white", "solid"});
  return t;
}
cv::Mat rowMask(cv::Size size, int y, int x0, int x1) {
  cv::Mat m = cv::Mat::zeros(size, CV_8U);
  cv::line(m, {x0, y}, {x1, y}, cv::Scalar(255), 1);
  return m;
}
}  // namespace

TEST_CASE("polyline samples are 1 px apart along the line, ends included") {
  const std::vector<TruthPolyline> lines = {{{{0, 0}, {3, 4}, {3, 10}}, "white", "solid"}};  // 5 + 6 px long
  const auto s = samplePolylines(lines, 1.0);
  REQUIRE(s.size() == 12);
  for (size_t i = 1; i < s.size(); ++i)
    CHECK(std::hypot(s[i].x - s[i - 1].x, s[i].y - s[i - 1].y) == doctest::Approx(1.0));
  CHECK(s.back().x == doctest::Approx(3));
  CHECK(s.back().y == doctest::Approx(10));
  // A length that is not a whole number of steps still ends on the last vertex.
  const auto t = samplePolylines({{{{0, 0}, {2.5, 0}}, "white", "solid"}}, 1.0);
  REQUIRE(t.size() == 4);
  CHECK(t.back().x == doctest::Approx(2.5));
}

TEST_CASE("a prediction on the truth line scores 1, one shifted by 4 px scores 0 at 3 px and 1 at 5 px") {
  const PolylineTruth t = horizontalLine(50, 10, 110);
  const PixelScore exact = scoreAgainstPolylines(rowMask(t.size, 50, 10, 110), t, 3.0);
  CHECK(exact.precision == doctest::Approx(1.0));
  CHECK(exact.recall == doctest::Approx(1.0));
  CHECK(exact.f1 == doctest::Approx(1.0));
  CHECK(exact.truth == 101);
  CHECK(exact.predicted == 101);
  const cv::Mat shifted = rowMask(t.size, 54, 10, 110);
  const PixelScore at3 = scoreAgainstPolylines(shifted, t, 3.0);
  CHECK(at3.precision == 0.0);
  CHECK(at3.recall == 0.0);
  CHECK(at3.f1 == 0.0);
  const PixelScore at5 = scoreAgainstPolylines(shifted, t, 5.0);
  CHECK(at5.precision == doctest::Approx(1.0));
  CHECK(at5.recall == doctest::Approx(1.0));
}

TEST_CASE("half the line found: recall one half, and as much again found elsewhere: precision one half") {
  const PolylineTruth t = horizontalLine(50, 10, 110);
  const PixelScore half = scoreAgainstPolylines(rowMask(t.size, 50, 10, 59), t, 3.0);
  CHECK(half.precision == doctest::Approx(1.0));
  // Truth points at x = 10..62 lie within 3 px of the predicted x = 10..59: 53 of 101.
  CHECK(half.recall == doctest::Approx(53.0 / 101.0));
  cv::Mat both = rowMask(t.size, 50, 10, 110);
  cv::line(both, {10, 90}, {110, 90}, cv::Scalar(255), 1);  // a false line 40 px away
  const PixelScore s = scoreAgainstPolylines(both, t, 5.0);
  CHECK(s.precision == doctest::Approx(0.5));
  CHECK(s.recall == doctest::Approx(1.0));
  CHECK(s.f1 == doctest::Approx(2.0 / 3.0));
}

TEST_CASE("empty prediction, and truth points outside the image") {
  const PolylineTruth t = horizontalLine(50, 150, 250);  // x > 199 lies outside the 200-px-wide image
  const cv::Mat none = cv::Mat::zeros(t.size, CV_8U);
  const PixelScore s0 = scoreAgainstPolylines(none, t, 5.0);
  CHECK(s0.precision == 0.0);
  CHECK(s0.recall == 0.0);
  CHECK(s0.f1 == 0.0);
  CHECK(s0.truth == 50);  // x = 150..199
  const PixelScore s = scoreAgainstPolylines(rowMask(t.size, 50, 150, 199), t, 1.0);
  CHECK(s.recall == doctest::Approx(1.0));
  CHECK(s.precision == doctest::Approx(1.0));
}

TEST_CASE("paint width: a filled paint band is all inside the truth when the width is recorded") {
  // A vertical line x = 100 from the horizon (y = 0) to the bottom row (y = 99), paint 11 px wide at the
  // bottom.
  PolylineTruth t;
  t.size = {200, 100};
  t.horizon_y = 0;
  t.lines.push_back({{{100, 99}, {100, 0}}, "white", "solid"});
  // The predicted paint: a wedge 11 px wide at the bottom, 1 px at the horizon.
  cv::Mat paint = cv::Mat::zeros(t.size, CV_8U);
  for (int y = 0; y < 100; ++y) {
    const int half = static_cast<int>(std::round(5.0 * y / 99.0));
    cv::line(paint, {100 - half, y}, {100 + half, y}, cv::Scalar(255), 1);
  }
  const PixelScore centre_line = scoreAgainstPolylines(paint, t, 1.0);
  CHECK(centre_line.recall == doctest::Approx(1.0));
  CHECK(centre_line.precision < 0.5);  // a 1-px centre line: most of the band lies farther than 1 px
  t.paint_width_px = 11;
  const cv::Mat raster = rasterisePolylineTruth(t);
  CHECK(cv::countNonZero(raster.row(99)) == 11);
  CHECK(cv::countNonZero(raster.row(1)) == 1);
  const PixelScore with_width = scoreAgainstPolylines(paint, t, 1.0);
  CHECK(with_width.precision == doctest::Approx(1.0));
  CHECK(with_width.recall == doctest::Approx(1.0));
}
