// `safedrive replay` end to end on a real recording that no imagery covers: the GoPro MAX clip
// (../shared/data/gopro-max, 315 frames 848x480) with its GPS5 track and its CORI orientation, against a
// database whose only view is on another continent. Every frame must be processed, say that there is no
// imagery for it (not that a match failed), and still carry the lanes detected on the live frame.
#include <doctest/doctest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"

using namespace sd;
using namespace sd::test;

TEST_CASE("replay: the GoPro clip with its GPS5 and CORI tracks, no imagery there: every frame says so") {
  const std::string video = dataPath("gopro-max/max-heromode.mp4");
  const std::string times = dataPath("gopro-max/max-heromode.frame_times.csv");
  const std::string telemetry = dataPath("gopro-max/max-heromode_telemetry_csv");
  const fs::path dir = tempDir("real-replay-gopro");
  const fs::path db = dir / "db";
  fs::create_directories(db);
  REQUIRE(cv::imwrite((db / "far.jpg").string(), cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 90, 90))));
  std::ofstream(db / "poses.csv") << "file,lat,lon,heading,pitch,fov\nfar.jpg,0.0,0.0,0,0,75\n";
  const fs::path out = dir / "run";
  const RunResult r =
      runSafedrive(shellJoin({"replay", "--video", video, "--frames-csv", times, "--poses", telemetry,
                              "--db-dir", db.string(), "--out", out.string(), "--no-progress"}));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);

  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  REQUIRE(lines.size() == 315);
  int with_pose = 0, no_imagery = 0, with_live = 0, tilted = 0;
  for (const json& l : lines) {
    CAPTURE(l.value("frame", -1));
    CHECK(l["status"] == "processed");
    CHECK(l["source"] == "none");
    CHECK(l.contains("live_lanes"));  // the live frame's own detection, drawn when nothing else is
    CHECK(fs::exists(out / l["lane_mask"].get<std::string>()));
    with_live += l.value("live_marker_px", 0) > 0 ? 1 : 0;
    if (l["pose"].is_null()) {
      CHECK(l.contains("pose_reason"));  // before the track gives a heading
      continue;
    }
    ++with_pose;
    const std::string why = l.value("source_reason", "");
    CHECK_MESSAGE(why.rfind("no imagery: ", 0) == 0, why);
    no_imagery += why.rfind("no imagery: ", 0) == 0 ? 1 : 0;
    // CORI gives the camera's attitude: a handheld clip is not level.
    if (std::abs(l["pose"]["pitch_deg"].get<double>()) > 1.0 ||
        std::abs(l["pose"]["roll_deg"].get<double>()) > 1.0)
      ++tilted;
  }
  CHECK(with_pose >= 300);
  CHECK(no_imagery == with_pose);
  CHECK(tilted >= with_pose / 2);
  CHECK(with_live > 0);
  const json summary = readJson(out / "summary.json");
  CHECK(summary["drops"].value("no_imagery", 0) == with_pose);
  CHECK(summary["drops"].value("no_match", 0) == 0);
  MESSAGE("GoPro clip: " << lines.size() << " frames, " << with_pose << " with a pose (all 'no imagery'), "
                         << tilted << " tilted over 1 deg, " << with_live << " with live paint");
  fs::remove_all(dir);
}
