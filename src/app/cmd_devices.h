#pragma once
#include <CLI/CLI.hpp>

namespace sd {

/// `safedrive devices`: the V4L2 cameras and the formats they offer.
void addDevicesCommand(CLI::App& app);

}  // namespace sd
