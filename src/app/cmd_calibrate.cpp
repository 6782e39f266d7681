#include "app/cmd_calibrate.h"

#include <cstdio>
#include <memory>

#include "io/chessboard_calibration.h"

namespace sd {

namespace {

struct CalibrateArgs {
  std::string pattern = "9x6";
  std::string dir, out;
  double square_m = 1.0;
};

}  // namespace

void addCalibrateCommand(CLI::App& app) {
  auto a = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "Calibrate a camera from chessboard photos (writes the YAML camera.calibration takes)");
  cmd->add_option("--chessboard", a->pattern, "inner corners of the board, COLSxROWS (default 9x6)");
  cmd->add_option("DIR", a->dir, "folder of chessboard photos of one camera at one resolution")->required();
  cmd->add_option("--out", a->out, "calibration YAML to write")->required();
  cmd->add_option("--square", a->square_m, "side of a square in metres (intrinsics do not depend on it)")
      ->check(CLI::PositiveNumber);
  cmd->callback([a]() {
    ChessboardOptions opt;
    opt.pattern = parseChessboardPattern(a->pattern);
    opt.square_m = a->square_m;
    const CalibrationResult r = calibrateChessboardDir(a->dir, opt);
    writeCalibration(a->out, r);
    const CameraIntrinsics& c = r.intrinsics;
    for (const auto& m : r.messages) std::printf("  skipped: %s\n", m.c_str());
    std::printf("board found in %zu of %zu images; RMS reprojection error %.3f px\n", r.used.size(),
                r.used.size() + r.skipped.size(), r.rms_px);
    std::printf("%dx%d: fx %.2f fy %.2f cx %.2f cy %.2f (horizontal field of view %.2f deg); distortion",
                c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.hfovDeg());
    for (double d : c.dist) std::printf(" %.5f", d);
    std::printf("\nwritten to %s (use it as camera.calibration)\n", a->out.c_str());
  });
}

}  // namespace sd
