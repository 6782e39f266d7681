// `safedrive eval`: metrics of a run against synth truth, with known answers.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/geodesy.h"
#include "sim/evaluation.h"
#include "sim/synth.h"
#include "sim/truth.h"
#include "test_support.h"

using namespace sd;
using namespace sd::sim;
namespace fs = std::filesystem;

TEST_CASE(
    "eval: a run with perfect, shifted and missing lane masks and offset candidates scores as expected") {
  const fs::path dir = test::tempDir("eval");
  SynthConfig cfg = loadScenario("",
                                 {"live.frames=4", "live.width=320", "live.height=240", "live.video=false",
                                  "database.end_m=6", "panoramas.enabled=false", "conditions.wear=1"},
                                 3);
  synthesize(cfg, (dir / "synth").string());
  const TruthSet truth = TruthSet::load((dir / "synth").string());
  REQUIRE(truth.live().size() == 4);
  REQUIRE(truth.db().size() == 4);

  // Frame 0: the truth mask itself, candidate 2 m east and 3 deg off. Frame 1: mask shifted 12 px right.
  // Frame 2: no overlay. Frame 3: the truth mask, no candidate.
  const fs::path run = dir / "run";
  fs::create_directories(run / "masks");
  std::ofstream jl(run / "frames.jsonl");
  for (int i = 0; i < 4; ++i) {
    const TruthFrame& tf = truth.live()[static_cast<std::size_t>(i)];
    nlohmann::json j = {{"frame", i}, {"t_s", tf.t_s}, {"source", i == 2 ? "none" : "relocalized"}};
    cv::Mat m = truth.mask(tf);
    if (i == 1) {
      cv::Mat shifted = cv::Mat::zeros(m.size(), m.type());
      m(cv::Rect(0, 0, m.cols - 12, m.rows)).copyTo(shifted(cv::Rect(12, 0, m.cols - 12, m.rows)));
      m = shifted;
    }
    if (i == 2) {
      j["lane_mask"] = nullptr;
    } else {
      const std::string f = "masks/" + std::to_string(i) + ".png";
      cv::imwrite((run / f).string(), m);
      j["lane_mask"] = f;
    }
    if (i < 3) {
      const LatLon c = destination(tf.pose.lat_deg, tf.pose.lon_deg, 90.0, 2.0);
      j["candidate"] = {{"lat", c.lat_deg},
                        {"lon", c.lon_deg},
                        {"heading_deg", tf.pose.heading_deg + 3.0},
                        {"pitch_deg", 0.0},
                        {"file", "db/000001.jpg"}};
    } else {
      j["candidate"] = nullptr;
    }
    jl << j.dump() << "\n";
  }
  jl.close();

  const test::RunResult r = test::runSafedrive("eval --truth '" + (dir / "synth").string() + "' --run '" +
                                               run.string() + "' --contact-frames 3");
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  std::ifstream mf(run / "metrics.json");
  const nlohmann::json m = nlohmann::json::parse(mf);
  const auto& fr = m["frames"];
  REQUIRE(fr.size() == 4);
  CHECK(fr[0]["system"]["f1_3px"].get<double>() == doctest::Approx(1.0));
  MESSAGE("perfect mask: line distance " << fr[0]["system"]["mean_line_dist_px"].get<double>() << " px");
  CHECK(fr[0]["system"]["mean_line_dist_px"].get<double>() < 1.0);
  CHECK(fr[0]["system"]["position_error_m"].get<double>() == doctest::Approx(2.0).epsilon(1e-6));
  CHECK(fr[0]["system"]["heading_error_deg"].get<double>() == doctest::Approx(3.0).epsilon(1e-6));
  const double f1_shift = fr[1]["system"]["f1_3px"].get<double>();
  const double dist_shift = fr[1]["system"]["mean_line_dist_px"].get<double>();
  MESSAGE("12 px shift: F1@3px " << f1_shift << ", F1@5px " << fr[1]["system"]["f1_5px"].get<double>()
                                 << ", line distance " << dist_shift << " px");
  CHECK(f1_shift < 0.5);
  CHECK(dist_shift > 3.5);  // measured 4.14
  CHECK(fr[2]["system"]["has_mask"] == false);
  CHECK(fr[2]["system"]["f1_3px"].get<double>() == 0.0);
  CHECK(fr[2]["system"]["mean_line_dist_px"].is_null());
  CHECK(fr[3]["system"]["position_error_m"].is_null());
  // Baseline: the detector on worn live frames finds no paint.
  CHECK(fr[0]["baseline"]["f1_3px"].get<double>() < 0.2);
  const auto& s = m["summary"];
  CHECK(s["frames_scored"] == 4);
  CHECK(s["system"]["frames_with_mask"] == 3);
  CHECK(s["system_position_error_m"]["n"] == 3);
  CHECK(s["system_position_error_m"]["mean"].get<double>() == doctest::Approx(2.0).epsilon(1e-6));
  CHECK(s["gps_position_error_m"]["n"] == 4);
  CHECK(s["sources"]["relocalized"] == 3);
  CHECK(fs::file_size(run / "f1_per_frame.png") > 1000);
  const cv::Mat sheet = cv::imread((run / "contact_sheet.png").string());
  CHECK(sheet.rows == 3 * 240);
  CHECK(sheet.cols == 4 * 320);
  // The library call the align test uses gives the same numbers.
  CHECK(truth.scoreLive(0, truth.mask(truth.live()[0])).at5.f1 == doctest::Approx(1.0));
}

TEST_CASE("eval: a malformed run file is an error naming the file and line") {
  const fs::path dir = test::tempDir("evalbad");
  SynthConfig cfg =
      loadScenario("",
                   {"live.frames=2", "live.width=64", "live.height=48", "live.video=false",
                    "database.end_m=2", "database.width=64", "database.height=48", "panoramas.enabled=false"},
                   1);
  synthesize(cfg, (dir / "synth").string());
  fs::create_directories(dir / "run");
  std::ofstream(dir / "run" / "frames.jsonl") << "{\"frame\":0,\"lane_mask\":null}\n{not json\n";
  const test::RunResult r = test::runSafedrive("eval --truth '" + (dir / "synth").string() + "' --run '" +
                                               (dir / "run").string() + "'");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("frames.jsonl:2") != std::string::npos);
}

TEST_CASE("eval: a GPS outage is scored by the frames inside it against the frames around it") {
  const fs::path dir = test::tempDir("eval-gap");
  SynthConfig cfg = loadScenario(
      "",
      {"live.frames=30", "live.width=320", "live.height=240", "live.video=false", "database.end_m=6",
       "panoramas.enabled=false", "live.fps=15", "gps.rate_hz=10", "gps.dropout_rate=0"},
      3);
  synthesize(cfg, (dir / "synth").string());
  const TruthSet truth = TruthSet::load((dir / "synth").string());
  REQUIRE(truth.live().size() == 30);
  const double t_end = truth.live().back().t_s;
  REQUIRE(t_end > 1.5);
  // The log rewritten with fixes every 0.1 s (at 0.05, 0.15, ...: between frames) but none between 0.85
  // and 1.45 s.
  {
    std::ofstream g(dir / "synth" / "live" / "gps.csv");
    g << "t_s,lat,lon\n" << std::setprecision(12);
    const auto& p = truth.live().front().pose;
    for (int k = 0; 0.05 + k * 0.1 <= t_end + 0.2; ++k)
      if (k <= 8 || k >= 14) g << 0.05 + k * 0.1 << "," << p.lat_deg << "," << p.lon_deg << "\n";
  }
  // The run: the truth mask on every frame but those inside the gap, which have none.
  const fs::path run = dir / "run";
  fs::create_directories(run / "masks");
  std::ofstream jl(run / "frames.jsonl");
  int inside = 0, around = 0;
  for (std::size_t i = 0; i < truth.live().size(); ++i) {
    const TruthFrame& tf = truth.live()[i];
    const bool in_gap = tf.t_s > 0.85 && tf.t_s < 1.45;
    inside += in_gap;
    around += !in_gap && tf.t_s > 0.85 - 0.6 && tf.t_s < 1.45 + 0.6;
    nlohmann::json j = {{"frame", i}, {"t_s", tf.t_s}, {"source", in_gap ? "none" : "relocalized"}};
    if (in_gap) {
      j["lane_mask"] = nullptr;
    } else {
      const std::string f = "masks/" + std::to_string(i) + ".png";
      cv::imwrite((run / f).string(), truth.mask(tf));
      j["lane_mask"] = f;
    }
    jl << j.dump() << "\n";
  }
  jl.close();
  REQUIRE(inside > 0);
  const test::RunResult r =
      test::runSafedrive("eval --truth '" + (dir / "synth").string() + "' --run '" + run.string() + "'");
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const nlohmann::json m = nlohmann::json::parse(std::ifstream(run / "metrics.json"));
  const auto& gaps = m["summary"]["gps_gaps"];
  REQUIRE(gaps.size() == 1);
  CHECK(gaps[0]["start_s"].get<double>() == doctest::Approx(0.85));
  CHECK(gaps[0]["end_s"].get<double>() == doctest::Approx(1.45));
  CHECK(gaps[0]["frames_in"] == inside);
  CHECK(gaps[0]["frames_around"] == around);
  CHECK(gaps[0]["system_f1_3px_in"].get<double>() == 0.0);
  CHECK(gaps[0]["system_f1_3px_around"].get<double>() == doctest::Approx(1.0));
  CHECK(r.output.find("GPS gap 0.850-1.450 s: F1@3px 0.000 over its " + std::to_string(inside) +
                      " frames, 1.000 over the " + std::to_string(around) + " around it") !=
        std::string::npos);
}
