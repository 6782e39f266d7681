// `safedrive db` end to end on synthetic drives the test renders: a build killed with SIGKILL keeps every
// committed batch and resumes without duplicates; `align --db store.sqlite` aligns exactly as the folder of
// the same views, scored against the simulator's truth; `db check` finds a blob the test damages.
#include <doctest/doctest.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "core/geodesy.h"
#include "io/imagery_store.h"
#include "io/pose_log.h"
#include "sim/synth.h"
#include "sim/truth.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

extern char** environ;

using namespace sd;
namespace fs = std::filesystem;

namespace {

// One world (seed 1), two drives through it: an earlier clear drive (its own line: starts 10 m earlier, no
// lateral offset) that fills the store, and a worn-paint drive to align. Rendered once per process; under a
// sanitizer shorter (30 and 16 frames instead of 90 and 50), the figures asserted in the Release build.
struct Drives {
  fs::path root, clear, worn;
  Drives() {
    root = test::tempDir("store-cli");
    clear = root / "clear";
    worn = root / "worn";
    const std::string scen = std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/";
    sim::synthesize(
        sim::loadScenario(scen + "clear.yaml",
                          {"live.frames=" + std::to_string(test::fullOr(90, 30)), "live.start_m=10",
                           "live.lateral_offset_m=0", "panoramas.enabled=false", "database.end_m=4"},
                          1),
        clear.string());
    sim::synthesize(sim::loadScenario(scen + "worn.yaml",
                                      {"live.frames=" + std::to_string(test::fullOr(50, 16)),
                                       "panoramas.enabled=false", "database.end_m=4"},
                                      1),
                    worn.string());
  }
  ~Drives() { fs::remove_all(root); }
  std::string buildArgs(const fs::path& out, int batch) const {
    return "db build --video '" + (clear / "live" / "video.mp4").string() + "' --frames-csv '" +
           (clear / "live" / "frame_times.csv").string() + "' --poses '" +
           (clear / "live" / "gps.csv").string() + "' --imu '" + (clear / "live" / "imu.csv").string() +
           "' --fov 75 --camera-height 1.4 --every-m 1 --batch " + std::to_string(batch) +
           " --no-progress --out '" + out.string() + "'";
  }
};

const Drives& drives() {
  static const Drives d;
  return d;
}

std::set<std::string> keysOf(const std::string& store) {
  const ImageryStore s(store);
  std::set<std::string> k;
  for (const auto& v : s.all()) k.insert(v.source + "|" + v.source_key);
  return k;
}

}  // namespace

TEST_CASE("db build: killed with SIGKILL mid-batch, the store keeps every committed batch and resumes") {
  const Drives& d = drives();
  const fs::path dir = test::tempDir("store-kill");
  const fs::path store = dir / "drive.sqlite";
  // The child runs the real build; the hook holds it with its third batch half written (transaction open)
  // and says so on stderr, where this test waits for it (no sleeping) before killing it.
  int err_pipe[2], in_pipe[2];
  REQUIRE(::pipe(err_pipe) == 0);
  REQUIRE(::pipe(in_pipe) == 0);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, in_pipe[0], STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&fa, err_pipe[1], STDERR_FILENO);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addclose(&fa, err_pipe[0]);
  posix_spawn_file_actions_addclose(&fa, in_pipe[1]);
  std::vector<std::string> env_s;
  for (char** e = environ; *e; ++e) env_s.emplace_back(*e);
  env_s.emplace_back("SAFEDRIVE_TEST_HOLD_AFTER_BATCHES=2");
  std::vector<char*> envp;
  for (auto& s : env_s) envp.push_back(s.data());
  envp.push_back(nullptr);
  const std::string cmd = "exec '" + std::string(SAFEDRIVE_BIN) + "' " + d.buildArgs(store, 4);
  std::vector<std::string> argv_s = {"/bin/sh", "-c", cmd};
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  REQUIRE(posix_spawn(&pid, "/bin/sh", &fa, nullptr, argv.data(), envp.data()) == 0);
  posix_spawn_file_actions_destroy(&fa);
  ::close(err_pipe[1]);
  ::close(in_pipe[0]);
  FILE* err = ::fdopen(err_pipe[0], "r");
  REQUIRE(err);
  std::string seen;
  char line[512];
  bool held = false;
  while (std::fgets(line, sizeof line, err)) {
    seen += line;
    if (std::string(line).find("holding after 2 batches") != std::string::npos) {
      held = true;
      break;
    }
  }
  REQUIRE_MESSAGE(held, "the build never reached its hold point; it said: " << seen);
  REQUIRE(::kill(pid, SIGKILL) == 0);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  std::fclose(err);
  ::close(in_pipe[1]);
  CHECK(WIFSIGNALED(status));
  CHECK(WTERMSIG(status) == SIGKILL);

  // Exactly the two committed batches survive; the open one is gone; the store is healthy.
  CHECK(ImageryStore(store.string()).count() == 8);
  const auto check = test::runSafedrive("db check --no-progress '" + store.string() + "'");
  CHECK_MESSAGE(check.exit_code == 0, check.output);

  // Resuming completes the build without duplicates: the same views as a build never interrupted.
  const auto resumed = test::runSafedrive(d.buildArgs(store, 4));
  REQUIRE_MESSAGE(resumed.exit_code == 0, resumed.output);
  CHECK(resumed.output.find("8 already there") != std::string::npos);
  const fs::path clean = dir / "clean.sqlite";
  const auto fresh = test::runSafedrive(d.buildArgs(clean, 4));
  REQUIRE_MESSAGE(fresh.exit_code == 0, fresh.output);
  const auto a = keysOf(store.string()), b = keysOf(clean.string());
  CHECK(a == b);
  CHECK(ImageryStore(store.string()).count() == static_cast<std::int64_t>(b.size()));
  CHECK(b.size() > static_cast<std::size_t>(test::fullOr(20, 10)));
  fs::remove_all(dir);
}

TEST_CASE(
    "db build + align and replay --db store.sqlite: the same alignment as the folder of the same views") {
  const Drives& d = drives();
  const fs::path dir = test::tempDir("store-align");
  const fs::path store = dir / "clear.sqlite";
  const auto built = test::runSafedrive(d.buildArgs(store, 16));
  REQUIRE_MESSAGE(built.exit_code == 0, built.output);
  MESSAGE(built.output.substr(built.output.find("db build:")));

  // Every stored view is where the clear drive's camera was, within the GPS noise (independent: the truth).
  const sim::TruthSet clear_truth = sim::TruthSet::load(d.clear.string());
  const ImageryStore s(store.string());
  const auto views = s.all();
  REQUIRE(views.size() > static_cast<std::size_t>(test::fullOr(20, 10)));
  for (const auto& v : views) {
    const int frame = std::stoi(v.source_key.substr(6));
    const auto& t = clear_truth.live()[static_cast<std::size_t>(frame)];
    CHECK(t.frame == frame);
    CHECK(distanceM(v.lat_deg, v.lon_deg, t.pose.lat_deg, t.pose.lon_deg) < 12.0);
    CHECK(v.camera_height_m == 1.4);
    CHECK(v.width == 640);
  }

  // The folder of the same views: the store's JPEG bytes and poses written out as a database folder.
  const fs::path folder = dir / "folder";
  fs::create_directories(folder);
  {
    std::string csv = "file,lat,lon,heading,pitch,fov,alt,roll,camera_height_m\n";
    for (const auto& v : views) {
      const auto full = s.get(v.id);
      char name[32], row[320];
      std::snprintf(name, sizeof name, "%06lld.jpg", static_cast<long long>(v.id));
      std::ofstream(folder / name, std::ios::binary) << full->jpeg;
      std::snprintf(row, sizeof row, "%s,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", name, v.lat_deg,
                    v.lon_deg, v.heading_deg, v.pitch_deg, v.fov_deg, v.alt_m, v.roll_deg, v.camera_height_m);
      csv += row;
    }
    std::ofstream(folder / "poses.csv") << csv;
  }

  const sim::TruthSet truth = sim::TruthSet::load(d.worn.string());
  PoseInterpolator gps(PoseInterpolatorOptions{}, readPoseLog((d.worn / "live" / "gps.csv").string()));
  double f1_store = 0, f1_folder = 0;
  int frames = 0, aligned = 0;
  for (const auto& f : truth.live()) {
    if (f.frame % 5 != 0) continue;
    const PoseLookup p = gps.at(f.t_s);
    REQUIRE_MESSAGE(p.ok(), p.reason);
    char guess[160], live[64];
    std::snprintf(guess, sizeof guess, "%.9f,%.9f,%.4f,%.4f", p.pose->lat_deg, p.pose->lon_deg,
                  p.pose->heading_deg, p.pose->pitch_deg);
    std::snprintf(live, sizeof live, "live/frames/%06d.png", f.frame);
    nlohmann::json res[2];
    double f1[2] = {0, 0};
    const std::string dbs[2] = {store.string(), folder.string()};
    for (int k = 0; k < 2; ++k) {
      const fs::path out = dir / ("out" + std::to_string(k) + "_" + std::to_string(f.frame));
      const auto run = test::runSafedrive("align --live '" + (d.worn / live).string() + "' --db '" + dbs[k] +
                                          "' --guess " + guess + " --fov 75 --out '" + out.string() + "'");
      std::ifstream in(out / "result.json");
      REQUIRE_MESSAGE(in, run.output);
      res[k] = nlohmann::json::parse(in);
      cv::Mat mask = cv::imread((out / "lane_mask.png").string(), cv::IMREAD_GRAYSCALE);
      if (run.exit_code != 0 || mask.empty()) mask = cv::Mat::zeros(480, 640, CV_8U);
      f1[k] = truth.scoreLive(f.frame, mask).at5.f1;
    }
    ++frames;
    aligned += res[0]["ok"].get<bool>() ? 1 : 0;
    CHECK(res[0]["ok"] == res[1]["ok"]);
    CHECK(res[0]["H_refined"] == res[1]["H_refined"]);
    CHECK(res[0]["inliers"] == res[1]["inliers"]);
    CHECK(f1[0] == f1[1]);
    f1_store += f1[0];
    f1_folder += f1[1];
  }
  f1_store /= frames;
  f1_folder /= frames;
  MESSAGE("worn frames against the clear drive's store: lane F1 @5px "
          << f1_store << " (folder of the same views " << f1_folder << "), " << aligned << "/" << frames
          << " aligned");
  CHECK(frames >= test::fullOr(10, 4));
  CHECK(aligned == frames);
  if (test::kAssertStatistics)
    CHECK(f1_store >= 0.85);  // floor just under the 0.873 measured on 2026-12-17 (README "Imagery store")

  // `replay` of the whole worn drive against the built store and against the folder of the same views: the
  // same frames.jsonl (apart from timings and the view's name) and so the same accuracy against the truth.
  std::vector<std::vector<nlohmann::json>> runs;
  for (const std::string& db : {std::string("--db"), std::string("--db-dir")}) {
    const fs::path out = dir / ("replay" + std::to_string(runs.size()));
    const std::string source = runs.empty() ? store.string() : folder.string();
    const auto run = test::runSafedrive(test::shellJoin(
        {"replay", "--video", (d.worn / "live" / "video.mp4").string(), "--frames-csv",
         (d.worn / "live" / "frame_times.csv").string(), "--poses", (d.worn / "live" / "gps.csv").string(),
         "--imu", (d.worn / "live" / "imu.csv").string(), db, source, "--fov", "75", "--no-progress", "--out",
         out.string()}));
    REQUIRE_MESSAGE(run.exit_code == 0, run.output);
    runs.push_back(test::readJsonl(out / "frames.jsonl"));
  }
  REQUIRE(runs[0].size() == truth.live().size());
  REQUIRE(runs[1].size() == runs[0].size());
  int relocalized = 0;
  for (std::size_t i = 0; i < runs[0].size(); ++i) {
    CAPTURE(i);
    nlohmann::json a = test::withoutTimings(runs[0][i]), b = test::withoutTimings(runs[1][i]);
    for (nlohmann::json* j : {&a, &b})
      if (j->contains("candidate")) {
        (*j)["candidate"].erase("file");  // "STORE#ID" against "FOLDER/000ID.jpg"
        (*j)["candidate"].erase("key");
      }
    CHECK(a == b);
    relocalized += runs[0][i].value("source", "") == "relocalized" ? 1 : 0;
  }
  const test::RunF1 r_store = test::meanLaneF1(truth, dir / "replay0", runs[0]),
                    r_folder = test::meanLaneF1(truth, dir / "replay1", runs[1]);
  MESSAGE("replay of the worn drive against the built store: lane F1 @3px "
          << r_store.at3 << " @5px " << r_store.at5 << " (folder " << r_folder.at3 << " / " << r_folder.at5
          << "), " << relocalized << "/" << runs[0].size() << " frames relocalized");
  CHECK(r_store.at5 == r_folder.at5);
  CHECK(relocalized >= static_cast<int>(runs[0].size()) / 2);  // aligned frames are compared, not only misses
  fs::remove_all(dir);
}

TEST_CASE("db check finds a damaged blob, db info reports and draws the store") {
  const Drives& d = drives();
  const fs::path dir = test::tempDir("store-check");
  const fs::path store = dir / "s.sqlite";
  const auto built = test::runSafedrive(d.buildArgs(store, 16));
  REQUIRE_MESSAGE(built.exit_code == 0, built.output);
  const auto ok = test::runSafedrive("db check --no-progress '" + store.string() + "'");
  CHECK_MESSAGE(ok.exit_code == 0, ok.output);
  const auto info =
      test::runSafedrive("db info '" + store.string() + "' --png '" + (dir / "cov.png").string() + "'");
  CHECK_MESSAGE(info.exit_code == 0, info.output);
  CHECK(info.output.find("source drive:video.mp4") != std::string::npos);
  const cv::Mat cov = cv::imread((dir / "cov.png").string());
  CHECK(!cov.empty());
  std::int64_t victim = 0;
  {
    ImageryStore s(store.string(), ImageryStore::Mode::kReadWrite);
    victim = s.all()[5].id;
    // Cut the JPEG in half, as a crashed writer outside SQLite might have.
    char sql[160];
    std::snprintf(sql, sizeof sql,
                  "UPDATE image_data SET jpeg = substr(jpeg, 1, length(jpeg) / 2) WHERE id = %lld",
                  static_cast<long long>(victim));
    REQUIRE(sqlite3_exec(s.handle(), sql, nullptr, nullptr, nullptr) == SQLITE_OK);
  }
  const auto bad = test::runSafedrive("db check --no-progress '" + store.string() + "'");
  CHECK(bad.exit_code == 1);
  CHECK_MESSAGE(
      bad.output.find("view " + std::to_string(victim) + ": undecodable image") != std::string::npos,
      bad.output);
  // A file that is no store is named as such.
  std::ofstream(dir / "x.sqlite") << "not a database at all, not a database at all, not a database";
  const auto no = test::runSafedrive("db info '" + (dir / "x.sqlite").string() + "'");
  CHECK(no.exit_code != 0);
  CHECK_MESSAGE(no.output.find("x.sqlite: not a SafeDrive imagery store") != std::string::npos, no.output);
  fs::remove_all(dir);
}
