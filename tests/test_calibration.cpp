// Chessboard calibration (io/chessboard_calibration.h, `safedrive calibrate`) on the real Udacity camera_cal
// photos, and undistortion of frames (io/undistort_source.h). The straightness check is independent of the
// calibration: an image left out of it, its board's rows and columns (straight on the board) measured as
// lines before and after undistortion.
#include <doctest/doctest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/chessboard_calibration.h"
#include "io/image_io.h"
#include "io/undistort_source.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

const cv::Size kBoard(9, 6);

/// A source of `n` copies of one image (sizes may change at frame `resize_at`).
class RepeatSource : public FrameSource {
 public:
  RepeatSource(cv::Mat img, int n, int resize_at = -1) : img_(std::move(img)), n_(n), resize_at_(resize_at) {}
  FrameRead read() override {
    if (i_ >= n_) return FrameRead::end();
    auto f = std::make_shared<Frame>();
    f->seq = static_cast<std::uint64_t>(i_);
    f->t_media_ns = sToNs(i_ / 10.0);
    f->image = img_;
    if (i_ == resize_at_) cv::resize(img_, f->image, cv::Size(img_.cols / 2, img_.rows / 2));
    ++i_;
    return FrameRead::ok(std::move(f));
  }
  std::optional<std::int64_t> frameCount() const override { return n_; }
  std::string describe() const override { return "repeat"; }

 private:
  cv::Mat img_;
  int n_, resize_at_, i_ = 0;
};

}  // namespace

TEST_CASE(
    "calibrate: the Udacity camera_cal photos -> a YAML loadCalibration reads, RMS reported and bounded") {
  const std::string dir = dataPath("udacity-advanced/camera_cal");
  const fs::path out = tempDir("calib") / "camera.yaml";
  const RunResult r = runSafedrive("calibrate --chessboard 9x6 " + dir + " --out " + out.string());
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK(r.output.find("RMS reprojection error") != std::string::npos);
  CHECK(r.output.find("board found in 15 of 20 images") != std::string::npos);
  // calibration1/4/5 show part of the board only; 7 and 15 are 1281x721: all said so
  CHECK(r.output.find("calibration15.jpg: 1281x721") != std::string::npos);
  CHECK(r.output.find("calibration1.jpg: the whole 9x6 board was not found") != std::string::npos);
  const CameraIntrinsics c = CameraIntrinsics::loadCalibration(out.string());
  CHECK(c.width == 1280);
  CHECK(c.height == 720);
  CHECK(c.fx > 1000);  // a dashcam of about 58 degrees horizontally
  CHECK(c.fx < 1300);
  CHECK(std::abs(c.fx / c.fy - 1) < 0.02);  // square pixels, within the fit's reach
  CHECK(std::abs(c.cx - 640) < 60);
  CHECK(std::abs(c.cy - 360) < 60);
  REQUIRE(c.dist.size() == 5);
  CHECK(c.dist[0] < -0.1);  // barrel distortion: the straight board edges bow visibly in the photos
  cv::FileStorage fs(out.string(), cv::FileStorage::READ);
  const double rms = fs["rms_reprojection_error_px"];
  MESSAGE("camera_cal: RMS " << rms << " px, fx " << c.fx << " fy " << c.fy << " k1 " << c.dist[0]);
  CHECK(rms > 0);
  CHECK(rms < 1.0);  // measured 0.853 px on these 15 photos
}

TEST_CASE("calibrate: undistortion straightens the board of each photo the calibration did not use") {
  const std::string dir = dataPath("udacity-advanced/camera_cal");
  ChessboardOptions opt;
  opt.pattern = kBoard;
  const CalibrationResult all = calibrateChessboardDir(dir, opt);
  REQUIRE(all.used.size() == 15);
  // Leave one out: each photo against a calibration from the other 14; its board found again in the
  // undistorted photo and its rows and columns measured as lines.
  double sum0 = 0, sum1 = 0;
  int bent = 0, lost = 0;
  for (std::size_t i = 0; i < all.used.size(); ++i) {
    CAPTURE(all.used[i]);
    std::vector<std::vector<cv::Point2f>> others = all.corners;
    others.erase(others.begin() + static_cast<std::ptrdiff_t>(i));
    const CalibrationResult cal = calibrateFromCorners(others, cv::Size(1280, 720), opt);
    const cv::Mat img = loadImageOrThrow(all.used[i]);
    RepeatSource src(img, 1);
    UndistortSource und(src, cal.intrinsics);
    const FrameRead fr = und.read();
    REQUIRE(fr.status == FrameStatus::kFrame);
    const auto after = findChessboard(fr.frame->image, kBoard);
    if (after.empty()) {  // the board reaches the border: undistortion pushes its outer corners out of frame
      MESSAGE(all.used[i] << ": the whole board is not in the undistorted photo");
      ++lost;
      continue;
    }
    const double s0 = chessboardLineStraightness(all.corners[i], kBoard);
    const double s1 = chessboardLineStraightness(after, kBoard);
    MESSAGE(fs::path(all.used[i]).filename().string()
            << ": RMS distance of the board's corners from straight lines " << s0 << " px -> " << s1
            << " px");
    CHECK(s1 < s0);  // straighter in every photo
    if (s0 > 1.0) {  // a board bent by more than a pixel (near the border) at least halves its bend
      CHECK(s1 < 0.5 * s0);
      ++bent;
    }
    sum0 += s0;
    sum1 += s1;
  }
  CHECK(lost <= 2);
  const double n = static_cast<double>(all.used.size()) - lost;
  MESSAGE("mean over " << n << " photos: " << sum0 / n << " px -> " << sum1 / n << " px; " << bent
                       << " bent by more than 1 px");
  CHECK(bent >= 2);  // calibration2 and 3 (19 and 20, bent more, leave the frame when undistorted)
  CHECK(sum1 < 0.6 * sum0);
}

TEST_CASE("line straightness: zero on a line, the bow of an arc otherwise") {
  std::vector<cv::Point2f> line, arc;
  for (int i = 0; i < 9; ++i) {
    line.emplace_back(10.f + 3.f * i, 5.f + 2.f * i);
    const double a = (i - 4) * 0.05;
    arc.emplace_back(static_cast<float>(1000 * std::sin(a)), static_cast<float>(1000 * std::cos(a)));
  }
  CHECK(lineResidualRms(line) < 1e-4);
  CHECK(lineResidualRms(arc) > 5);  // sagitta 1000 (1 - cos 0.2) = 20 px
}

TEST_CASE("calibrate: errors name the folder (no board, no image, no folder) and the pattern text") {
  const fs::path dir = tempDir("calib_noboard");
  cv::Mat noise(480, 640, CV_8UC3);
  cv::randu(noise, 0, 255);
  for (int i = 0; i < 3; ++i) writeImageOrThrow((dir / ("img" + std::to_string(i) + ".png")).string(), noise);
  ChessboardOptions opt;
  std::string err = errorOf([&] { calibrateChessboardDir(dir.string(), opt); });
  CHECK(err.find(dir.string()) != std::string::npos);
  CHECK(err.find("found in 0 of 3 images") != std::string::npos);
  const RunResult r =
      runSafedrive("calibrate --chessboard 9x6 " + dir.string() + " --out " + (dir / "c.yaml").string());
  CHECK(r.exit_code != 0);
  CHECK(r.output.find(dir.string()) != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "c.yaml"));

  const fs::path empty = tempDir("calib_empty");
  err = errorOf([&] { calibrateChessboardDir(empty.string(), opt); });
  CHECK(err.find(empty.string() + ": no image") != std::string::npos);
  err = errorOf([&] { calibrateChessboardDir((empty / "missing").string(), opt); });
  CHECK(err.find((empty / "missing").string() + ": no such folder") != std::string::npos);
  CHECK(errorOf([] { parseChessboardPattern("9by6"); }).find("'9by6'") != std::string::npos);
  CHECK(parseChessboardPattern("7x5") == cv::Size(7, 5));
}

TEST_CASE(
    "undistort source: maps once, output camera = the calibration's fx centred, passthrough without one") {
  CameraIntrinsics cal;
  cal.width = 1280;
  cal.height = 720;
  cal.fx = 1150;
  cal.fy = 1140;
  cal.cx = 660;
  cal.cy = 380;
  cal.dist = {-0.25, 0.05, 0, 0, 0};
  cv::Mat img(360, 640, CV_8UC3, cv::Scalar(40, 80, 120));
  cv::line(img, {0, 10}, {639, 10}, cv::Scalar(255, 255, 255), 3);
  {
    RepeatSource src(img, 5);
    UndistortSource und(src, cal);
    int n = 0;
    while (auto f = und.next()) {
      CHECK(f.value()->image.size() == img.size());
      CHECK(f.value()->seq == static_cast<std::uint64_t>(n));
      ++n;
    }
    CHECK(n == 5);
    CHECK(und.mapsComputed() == 1);
    CHECK(und.output().width == 640);
    CHECK(und.output().fx == doctest::Approx(575));  // 1150 at half the width
    CHECK(und.output().fy == und.output().fx);
    CHECK(und.output().cx == doctest::Approx(319.5));
    CHECK(und.output().dist.empty());
    // the pipeline's field of view (the calibration's hfov, cmd_replay) is the output camera's
    CHECK(und.output().hfovDeg() == doctest::Approx(cal.scaled(640, 360).hfovDeg()));
  }
  {
    RepeatSource src(img, 3);
    UndistortSource pass(src, std::string());
    CHECK_FALSE(pass.active());
    auto f = pass.next();
    REQUIRE(f.has_value());
    CHECK(f.value()->image.data == img.data);  // untouched
  }
  {
    RepeatSource src(img, 4, 2);
    UndistortSource und(src, cal);
    CHECK(und.next().has_value());
    CHECK(und.next().has_value());
    CHECK_FALSE(und.next().has_value());
    CHECK(und.lastError().find("320x180, the first was 640x360") != std::string::npos);
    CHECK_FALSE(und.next().has_value());  // the error repeats
  }
  const fs::path bad = tempDir("calib_bad") / "bad.yaml";
  std::ofstream(bad) << "%YAML:1.0\n---\nimage_width: 640\n";
  RepeatSource src(img, 1);
  CHECK(errorOf([&] { UndistortSource u(src, bad.string()); }).find(bad.string()) != std::string::npos);
}
