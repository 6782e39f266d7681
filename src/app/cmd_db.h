#pragma once
#include <functional>
#include <string>
#include <vector>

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

class ImageryProvider;

/// What `safedrive db fetch-gsv` and `fetch-mapillary` take: a route, the store to fill, and what to ask
/// the provider for at each point.
struct DbFetchArgs {
  std::string route;                  ///< GPX or any pose log (io/poses/registry.h)
  std::string route_format = "auto";  ///< its format (auto: detected)
  std::string out;                    ///< the store: created, or filled further without duplicates
  std::string config;                 ///< YAML config (camera fov, the provider's section)
  std::vector<std::string> sets;      ///< "section.key=value" overrides
  std::string base_url;               ///< the service's base URL (overrides <section>.base_url)
  double every_m = 10.0;              ///< a request every this many metres along the route
  double fov_deg = 0;                 ///< horizontal fov of the live camera (0: the config's camera)
  int width = 640, height = 480;      ///< the live camera's frame size (Street View: at most 640 per side)
  double pitch_deg = 0;               ///< pitch of the requested views
  bool progress = true;               ///< progress on stderr
};

struct DbFetchSummary {
  long long points = 0, stored = 0, already = 0, no_imagery = 0, failed = 0, not_tried = 0;
  long long requests = 0;             ///< HTTP requests (every attempt)
  std::string stopped;                ///< why the walk stopped early (key refused, quota), "" when it did not
  std::vector<std::string> failures;  ///< the first failure messages (no key or token in them)
  double seconds = 0;
};

/// Walks the route, one provider request every a.every_m, storing what it fetches. A point that fails is
/// counted and the walk goes on; a refused key or a used-up quota stops it (no later point would work).
/// Throws std::runtime_error when nothing could be fetched (nothing stored, nothing stored already), naming
/// the counts and the first failure.
DbFetchSummary runDbFetch(const DbFetchArgs& a, ImageryProvider& provider);

/// Registers `safedrive db` (build, import, info, check, fetch-gsv, fetch-mapillary).
void addDbCommand(CLI::App& app);

}  // namespace sd
