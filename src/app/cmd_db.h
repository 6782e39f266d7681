#pragma once
#include <functional>
#include <string>

namespace CLI {
class App;
}

namespace sd {

/// What `safedrive db build` takes: an earlier clear drive (video + frame times + pose log).
struct DbBuildArgs {
  std::string video, frames_csv, poses, imu, out, config, source, licence;
  double every_m = 2.0;        ///< keep a frame each time the car has moved this far
  double fov_deg = 0;          ///< horizontal fov of the drive's camera (0: the config's camera)
  double camera_height_m = 0;  ///< the camera above the road (0 = unknown)
  int batch = 50;              ///< views per transaction
  int jpeg_quality = 92;       ///< JPEG quality of the stored frames
  bool progress = true;        ///< progress bar on stderr (when it is a terminal)
};

struct DbBuildSummary {
  long long frames = 0, stored = 0, skipped_existing = 0, no_pose = 0;
  double seconds = 0;
};

/// Builds (or resumes building) a store from a drive. Throws naming the file at fault.
DbBuildSummary runDbBuild(const DbBuildArgs& a);

/// What `safedrive db import` takes: a folder of images (or panoramas) and their poses CSV.
struct DbImportArgs {
  std::string dir, poses, out, source, licence;  ///< poses empty: DIR/poses.csv
  double fov_deg = 0;                            ///< fov of every image when the CSV has no fov column
  int batch = 50;                                ///< views per transaction
  bool progress = true;                          ///< progress on stderr
  bool verbose = true;                           ///< a summary line on stdout
};

/// Imports (or resumes importing) a folder into a store; returns the number of new views. Throws naming the
/// file (and CSV line) at fault.
long long runDbImport(const DbImportArgs& a);

/// Registers `safedrive db` (build, import, info, check).
void addDbCommand(CLI::App& app);

}  // namespace sd
