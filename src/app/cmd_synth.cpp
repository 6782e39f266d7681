#include "app/cmd_synth.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/progress.h"
#include "sim/synth.h"

namespace sd {

namespace {

const char* kSynthHelp =
    R"(Renders a georeferenced synthetic street (default origin 44.9745, -93.2705) with exact ground truth.

Output folder OUT:
  scenario.yaml                 effective settings (usable again as --scenario OUT/scenario.yaml)
  db/NNNNNN.jpg, db/poses.csv   clear database drive (file,lat,lon,heading,pitch,fov,alt,roll) for `safedrive align`
  panoramas/pano_NNNN.jpg       equirectangular 360 degree captures; panoramas/index.csv:
                                pano_id,file,lat,lon,alt,heading,station_m (heading = capture car = image centre)
  live/video.mp4                degraded live drive (H.264); live/frames/NNNNNN.png the same frames lossless
  live/frame_times.csv          frame_index,pts_time_s
  live/gps.csv                  t_s,lat,lon,alt_m,heading_deg,speed_mps,accuracy_m (noise, rate, outages)
  live/imu.csv                  t_s,pitch_deg,roll_deg
  truth/live.jsonl, db.jsonl    per frame: exact pose, station, lateral offset, files, visible lane polylines
                                (id, color yellow|white, style solid|dashed, points in pixels)
  truth/{live,db}/NNNNNN_mask.png    255 = visible lane-marker paint (occlusion respected, same in every condition)
  truth/{live,db}/NNNNNN_labels.png  marker class per pixel (see truth/world.json)

Scenarios (config/scenarios/NAME.yaml): clear, worn, snow, night, fog, mixed. Sections and keys: world, conditions,
db_conditions, database, live, gps, imu, panoramas, truth (see OUT/scenario.yaml for every key and its value).)";

}  // namespace

void addSynthCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand("synth", "Render a synthetic street recording with exact ground truth");
  cmd->footer(kSynthHelp);
  struct Args {
    std::string scenario = "clear";
    std::string out;
    long long seed = 1;
    int frames = -1;
    std::vector<std::string> sets;
    bool quiet = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--scenario", a->scenario, "scenario name (config/scenarios/NAME.yaml) or a .yaml path")
      ->capture_default_str();
  cmd->add_option("--out", a->out, "output folder")->required();
  // Out-of-range numbers are errors naming the flag (a negative --frames used to fall back to the
  // scenario's).
  cmd->add_option("--seed", a->seed, "random seed: same seed and settings give byte-identical files")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--frames", a->frames, "live frames (overrides live.frames)")->check(CLI::Range(1, 100000));
  cmd->add_option("--set", a->sets, "section.key=value override, repeatable (e.g. conditions.fog=0.5)");
  cmd->add_flag("--quiet", a->quiet, "no progress bar");
  cmd->callback([a]() {
    std::vector<std::string> sets = a->sets;
    if (a->frames > 0) sets.push_back("live.frames=" + std::to_string(a->frames));
    const sim::SynthConfig cfg = sim::loadScenario(a->scenario, sets, static_cast<std::uint64_t>(a->seed));
    sim::SynthSummary s;
    {
      ProgressBar bar("synth", !a->quiet);
      s = sim::synthesize(cfg, a->out,
                          [&](const std::string& phase, double f) { bar.updateFraction(f, phase); });
    }
    std::printf("synth: %s -> %s: %d database images, %d panoramas, %d live frames in %.1f s\n",
                a->scenario.c_str(), a->out.c_str(), s.db_images, s.panoramas, s.live_frames, s.seconds);
  });
}

}  // namespace sd
