#include "app/cmd_devices.h"

#include <cstdio>
#include <memory>

#include "io/v4l2_camera.h"

namespace sd {

void addDevicesCommand(CLI::App& app) {
  auto dir = std::make_shared<std::string>("/dev");
  CLI::App* cmd =
      app.add_subcommand("devices", "List the V4L2 cameras (/dev/video*) and the formats they offer");
  cmd->add_option("--dev-dir", *dir, "where to look for video* nodes (default /dev)");
  cmd->callback([dir]() {
    auto io = libv4l2Io();
    const auto devices = listV4l2Devices(*io, *dir);
    int cameras = 0;
    for (const auto& d : devices) {
      if (!d.error.empty()) {
        std::printf("%s: %s\n", d.path.c_str(), d.error.c_str());
        continue;
      }
      if (!d.capture) {
        std::printf("%s: %s (%s): not a capture device (metadata or output node)\n", d.path.c_str(),
                    d.card.c_str(), d.driver.c_str());
        continue;
      }
      ++cameras;
      std::printf("%s: %s (%s, %s)\n", d.path.c_str(), d.card.c_str(), d.driver.c_str(), d.bus.c_str());
      for (const auto& f : d.formats) std::printf("  %s\n", f.text().c_str());
    }
    if (cameras == 0) std::printf("no cameras found (no V4L2 capture device in %s)\n", dir->c_str());
  });
}

}  // namespace sd
