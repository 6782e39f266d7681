#pragma once
// `safedrive synth`: writes a complete synthetic recording with exact truth into one folder (layout in
// src/sim/README.md): the clear database drive (OUT/db, poses.csv), Street-View-like panoramas
// (OUT/panoramas), the degraded live drive as a user would record it (OUT/live: video, frames, frame times,
// GPS and IMU logs) and the truth (OUT/truth). Same seed and settings -> byte-identical files.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/config.h"
#include "sim/sim_options.h"

namespace sd::sim {

struct SynthConfig {
  std::uint64_t seed = 1;
  WorldOptions world;
  ConditionOptions conditions;     ///< live drive
  ConditionOptions db_conditions;  ///< database drive and panoramas
  DatabaseOptions database;
  LiveOptions live;
  GpsOptions gps;
  ImuOptions imu;
  PanoramaOptions panoramas;
  TruthOptions truth;

  /// Reads every section (unknown sections and keys are errors naming the file and key).
  void read(ConfigReader& r);
  /// The effective settings as a scenario YAML (readable again with --scenario PATH).
  std::string yaml() const;
};

/// The scenario file for a name ("clear", "worn", ...: config/scenarios/NAME.yaml next to the working folder
/// or the executable, or $SAFEDRIVE_SCENARIOS/NAME.yaml) or a path to a .yaml file. "clear" needs no file
/// (the defaults). Returns an empty string for the defaults; throws naming the places it looked.
std::string findScenario(const std::string& name_or_path);

/// Loads a scenario plus "section.key=value" overrides.
SynthConfig loadScenario(const std::string& name_or_path, const std::vector<std::string>& overrides,
                         std::uint64_t seed);

struct SynthSummary {
  int db_images = 0;
  int panoramas = 0;
  int live_frames = 0;
  double seconds = 0;
};

/// fraction in [0, 1] with the phase in words; called from worker threads one at a time.
using ProgressFn = std::function<void(const std::string& phase, double fraction)>;

/// Writes the recording into out_dir (created; existing files of the same names are replaced).
/// Throws naming the file or tool at fault.
SynthSummary synthesize(const SynthConfig& cfg, const std::string& out_dir, const ProgressFn& progress = {});

}  // namespace sd::sim
