#pragma once
#include <CLI/CLI.hpp>

namespace sd {

/// `safedrive calibrate --chessboard 9x6 DIR --out FILE`: camera calibration from chessboard photos.
void addCalibrateCommand(CLI::App& app);

}  // namespace sd
