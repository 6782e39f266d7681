#include "app/cmd_eval.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <string>

#include "pipeline/config_loader.h"
#include "sim/evaluation.h"
#include "sim/truth.h"
#include "stages/lane_detector.h"

namespace sd {

namespace {
const char* kEvalHelp =
    R"(Reads TRUTH (a `safedrive synth` output folder) and RUN (frames.jsonl with lane_mask PNGs and the chosen
candidate per live frame, as `safedrive replay` writes it). Writes into OUT (default: RUN):
  metrics.json        per frame and summary: lane-pixel precision/recall/F1 at 3 and 5 px, mean distance from the truth
                      polylines to the nearest predicted lane pixel, candidate position (m) and heading (deg) error;
                      the lateral lane error in metres 10 m ahead, the share of frames with an alignment;
                      the baseline "visual detection on the live frame only" (the config's LaneDetector, the same
                      detector the run used, on the live frame alone) scored the same way; the GPS log's position
                      error as the pose baseline.
  f1_per_frame.png    F1 at 3 px per frame, run and baseline
  contact_sheet.png   live frame | truth | result | baseline for a few frames)";
}  // namespace

void addEvalCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Score a run against a synthetic recording's ground truth");
  cmd->footer(kEvalHelp);
  struct Args {
    std::string truth, run, out, config;
    std::vector<std::string> sets;
    int contact = 4;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--truth", a->truth, "synth output folder (with truth/)")->required();
  cmd->add_option("--run", a->run, "run folder (with frames.jsonl)")->required();
  cmd->add_option("--out", a->out, "where to write metrics.json and the plots (default: the run folder)");
  cmd->add_option("--contact-frames", a->contact, "rows of the contact sheet")->capture_default_str();
  cmd->add_option("--config", a->config,
                  "config YAML whose lanes section is the live-only baseline's detector "
                  "(default: the built-in config/default.yaml)");
  cmd->add_option("--set", a->sets, "override a config key: section.key=value (repeatable)");
  cmd->callback([a]() {
    const sim::TruthSet truth = sim::TruthSet::load(a->truth);
    const SafeDriveConfig cfg = loadConfig(a->config, a->sets);
    const LaneDetector detector{cfg.lanes};
    const sim::BaselineDetector baseline = [&detector](const cv::Mat& bgr) {
      return detector.detect(bgr).marker_mask;
    };
    sim::EvalOptions opt;
    opt.contact_frames = a->contact;
    const std::string out = a->out.empty() ? a->run : a->out;
    const nlohmann::json m = sim::evaluateRun(truth, a->run, baseline, out, opt);
    const auto& s = m["summary"];
    // Empty or unusable input is an error, never an empty success (a run of no frames scores NaN).
    if (s["frames_scored"].get<int>() == 0)
      throw std::runtime_error(a->run +
                               ": no frame of the run to score (empty frames.jsonl, or no frame of " +
                               a->truth + " in it)");
    auto num = [](const nlohmann::json& j) { return j.is_number() ? j.get<double>() : -1.0; };
    std::printf(
        "eval: %d frames; run F1@3px %.3f F1@5px %.3f; baseline F1@3px %.3f F1@5px %.3f -> %s/metrics.json\n",
        s["frames_scored"].get<int>(), num(s["system"]["f1_3px"]), num(s["system"]["f1_5px"]),
        s["baseline"].is_null() ? -1.0 : num(s["baseline"]["f1_3px"]),
        s["baseline"].is_null() ? -1.0 : num(s["baseline"]["f1_5px"]), out.c_str());
    std::printf("%s", sim::gpsGapsText(s, "  ").c_str());
  });
}

}  // namespace sd
