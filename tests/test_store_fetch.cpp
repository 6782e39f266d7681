// An imagery store with the Street View provider behind it, in `safedrive replay`, against a local server on
// 127.0.0.1 (a free port, listening before the first request) that speaks the Street View Static API
// (../shared/reference/formats.md) and serves renders of the drive's own synthetic world: the store starts
// empty, the prefetcher's positions are filled off the frame path, each view is requested once across two
// replays and the second asks the service nothing; a dead service is one clear message (the service and its
// URL, never the key) and a run that goes on without imagery.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>

#include "core/camera.h"
#include "core/geodesy.h"
#include "http_test_server.h"
#include "io/http_client.h"
#include "io/imagery_store.h"
#include "pipeline/cached_views.h"
#include "sim/renderer.h"
#include "sim/rng.h"
#include "sim/scene.h"
#include "sim/synth.h"
#include "sim/world.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

const char* const kKey = "AIzaSTOREFETCH-5d2e8c1b7a9f";

struct EnvVar {
  std::string name;
  EnvVar(std::string n, const std::string& v) : name(std::move(n)) { ::setenv(name.c_str(), v.c_str(), 1); }
  ~EnvVar() { ::unsetenv(name.c_str()); }
};

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// The drive's world (scenario.yaml of the synth run) as a service sees it: a view every spacing_m metres
// along the database lane, rendered in the database drive's clear conditions. The fake services below derive
// from it.
struct DriveWorld {
  sim::SynthConfig cfg;
  std::shared_ptr<const sim::World> world;
  sim::Scene scene;
  sim::Renderer renderer;
  double spacing_m = 5;
  std::mutex mu;

  explicit DriveWorld(const fs::path& synth_dir)
      : cfg(sim::loadScenario((synth_dir / "scenario.yaml").string(), {}, 1)),
        world(std::make_shared<const sim::World>(cfg.world, cfg.seed)),
        scene(world, sim::hashCombine(cfg.seed, sim::hashName("db"))),
        renderer(scene) {}

  /// The k-th view's pose, looking along the road.
  GeoPose viewPose(int k) const {
    return world->poseOnRoad(spacing_m * k, cfg.database.lateral_m, cfg.database.camera_height_m, 0, 0, 0);
  }
  static HttpTestReply json(const nlohmann::json& j, int status = 200) {
    HttpTestReply r;
    r.status = status;
    r.body = j.dump();
    return r;
  }
  /// View k rendered at `pose` (its angles) with a camera of that fov and size, as a JPEG reply.
  HttpTestReply jpeg(int k, const GeoPose& pose, double fov_deg, int w, int h) {
    const cv::Mat img = renderer
                            .render(pose, CameraIntrinsics::fromFov(fov_deg, w, h), cfg.db_conditions,
                                    sim::hashCombine(cfg.seed, static_cast<std::uint64_t>(k)))
                            .image;
    std::vector<unsigned char> buf;
    REQUIRE(cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, 92}));
    HttpTestReply r;
    r.content_type = "image/jpeg";
    r.body.assign(buf.begin(), buf.end());
    return r;
  }
};

// Street View over the drive's world: a panorama every 5 m, rendered at the requested angles.
struct DriveStreetView : DriveWorld {
  bool down = false;                  // every request answered 500
  std::map<std::string, int> images;  // image request (pano, angles, size) -> times requested
  int metadata = 0;

  using DriveWorld::DriveWorld;
  GeoPose pano(int k) const { return viewPose(k); }

  HttpTestReply operator()(const HttpTestRequest& q) {
    if (down) return json({{"error", "down"}}, 500);
    if (!q.params.count("key") || q.params.at("key") != kKey) return json({{"status", "REQUEST_DENIED"}});
    if (q.path == "/maps/api/streetview/metadata") {
      {
        std::lock_guard<std::mutex> lock(mu);
        ++metadata;
      }
      double lat = 0, lon = 0;
      if (std::sscanf(q.params.at("location").c_str(), "%lf,%lf", &lat, &lon) != 2)
        return json({{"status", "INVALID_REQUEST"}});
      int best = -1;
      double best_d = 1e9;
      for (int k = 0; spacing_m * k <= world->road().length(); ++k) {
        const GeoPose p = pano(k);
        const double d = distanceM(lat, lon, p.lat_deg, p.lon_deg);
        if (d < best_d) best_d = d, best = k;
      }
      if (best < 0 || best_d > std::stod(q.params.at("radius"))) return json({{"status", "ZERO_RESULTS"}});
      const GeoPose p = pano(best);
      return json({{"status", "OK"},
                   {"pano_id", "drive-" + std::to_string(best)},
                   {"location", {{"lat", p.lat_deg}, {"lng", p.lon_deg}}},
                   {"date", "2024-05"},
                   {"copyright", "(c) test"}});
    }
    if (q.path != "/maps/api/streetview") return json({{"error", "no such path"}}, 404);
    int w = 0, h = 0, k = -1;
    if (std::sscanf(q.params.at("size").c_str(), "%dx%d", &w, &h) != 2 ||
        std::sscanf(q.params.at("pano").c_str(), "drive-%d", &k) != 1)
      return json({{"error", "bad request"}}, 400);
    {
      std::lock_guard<std::mutex> lock(mu);
      ++images[q.params.at("pano") + " h" + q.params.at("heading") + " p" + q.params.at("pitch") + " f" +
               q.params.at("fov") + " " + q.params.at("size")];
    }
    GeoPose pose = pano(k);
    pose.heading_deg = std::stod(q.params.at("heading"));
    pose.pitch_deg = std::stod(q.params.at("pitch"));
    return jpeg(k, pose, std::stod(q.params.at("fov")), w, h);
  }

  int imageRequests() {
    std::lock_guard<std::mutex> lock(mu);
    int n = 0;
    for (const auto& [k, v] : images) n += v;
    return n;
  }
};

// Replay arguments for the drive against the store `db` with `service` ("gsv" -> the streetview section,
// "mapillary") behind it at base_url, retrying fast.
std::vector<std::string> replayAgainst(const Drive& d, const fs::path& out, const std::string& db,
                                       const std::string& base_url, const std::string& service = "gsv") {
  const std::string section = service == "gsv" ? "streetview" : service;
  std::vector<std::string> args =
      d.replayArgs(out, {"--set", "provider.service=" + service, "--set", section + ".base_url=" + base_url,
                         "--set", section + ".retries=1", "--set", section + ".backoff_s=0.01", "--set",
                         section + ".backoff_max_s=0.02", "--set", section + ".total_timeout_s=5"});
  const auto it = std::find(args.begin(), args.end(), "--db-dir");
  REQUIRE(it != args.end());
  *(it + 1) = db;
  return args;
}

// Mapillary v4 over the drive's world: an image every 5 m along the database lane looking along it, in the
// database drive's clear conditions, 640x480 at the live camera's 75 deg fov (camera_parameters' focal is
// relative to the larger side), its thumbnail on the same server.
const char* const kMapillaryToken = "MLY|storefetch|7e1d2c3b4a59";

struct DriveMapillary : DriveWorld {
  std::string base;                   // the server's, for the thumbnail URLs
  std::map<std::string, int> thumbs;  // image id -> times its thumbnail was requested
  int searches = 0;

  using DriveWorld::DriveWorld;
  GeoPose image(int k) const { return viewPose(k); }
  HttpTestReply operator()(const HttpTestRequest& q) {
    const double focal = 0.5 / std::tan(37.5 * M_PI / 180.0);  // 75 deg across the larger side
    if (q.path == "/images") {
      if (!q.params.count("access_token") || q.params.at("access_token") != kMapillaryToken)
        return json({{"error", {{"message", "Invalid OAuth access token."}, {"code", 190}}}}, 401);
      double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
      if (std::sscanf(q.params.at("bbox").c_str(), "%lf,%lf,%lf,%lf", &x0, &y0, &x1, &y1) != 4)
        return json({{"error", "bbox"}}, 400);
      {
        std::lock_guard<std::mutex> lock(mu);
        ++searches;
      }
      nlohmann::json data = nlohmann::json::array();
      for (int k = 0; spacing_m * k <= world->road().length(); ++k) {
        const GeoPose p = image(k);
        if (p.lon_deg < x0 || p.lon_deg > x1 || p.lat_deg < y0 || p.lat_deg > y1) continue;
        data.push_back({{"id", "77" + std::to_string(k)},
                        {"computed_geometry", {{"type", "Point"}, {"coordinates", {p.lon_deg, p.lat_deg}}}},
                        {"computed_compass_angle", p.heading_deg},
                        {"captured_at", 1700000000000LL},
                        {"is_pano", false},
                        {"camera_parameters", {focal, 0.0, 0.0}},
                        {"thumb_1024_url", base + "/thumb/77" + std::to_string(k) + "?stp=expiring"}});
      }
      return json({{"data", data}});
    }
    int k = -1;
    if (std::sscanf(q.path.c_str(), "/thumb/77%d", &k) != 1 || k < 0)
      return json({{"error", "not found"}}, 404);
    {
      std::lock_guard<std::mutex> lock(mu);
      ++thumbs["77" + std::to_string(k)];
    }
    return jpeg(k, image(k), 75, 640, 480);
  }
  int thumbRequests() {
    std::lock_guard<std::mutex> lock(mu);
    int n = 0;
    for (const auto& [id, c] : thumbs) n += c;
    return n;
  }
};

// The secret (a key or token) is in none of the runs' outputs and in no JSON, JSONL or store file under root,
// plain or URL-escaped.
void checkSecretNowhere(const std::string& secret, const std::vector<std::string>& outputs,
                        const fs::path& root) {
  for (const std::string& out : outputs) CHECK(out.find(secret) == std::string::npos);
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file() && (e.path().extension() == ".json" || e.path().extension() == ".jsonl" ||
                                e.path().extension() == ".sqlite")) {
      CAPTURE(e.path().string());
      const std::string text = readAll(e.path());
      CHECK(text.find(secret) == std::string::npos);
      CHECK(text.find(HttpClient::escape(secret)) == std::string::npos);
    }
}

int relocalizedFrames(const fs::path& out) {
  int n = 0;
  for (const auto& l : readJsonl(out / "frames.jsonl")) n += l.value("source", "") == "relocalized" ? 1 : 0;
  return n;
}

}  // namespace

TEST_CASE("replay: a store in front of Street View: each view requested once across two replays") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  const Drive d = makeWornDrive("store-fetch", 24);
  const fs::path root = d.dir.parent_path();
  DriveStreetView fake(d.dir);
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  const std::string base = server.base() + "/maps/api/streetview";
  const fs::path store = root / "gsv.sqlite";

  // The first replay: the store does not exist; it is created and filled as the drive goes.
  const RunResult r1 = runSafedrive(shellJoin(replayAgainst(d, root / "run1", store.string(), base)));
  INFO(r1.output);
  REQUIRE(r1.exit_code == 0);
  const int images1 = fake.imageRequests(), metadata1 = fake.metadata;
  std::int64_t stored = 0;
  {
    ImageryStore s(store.string());
    stored = s.count();
    CHECK(s.check().problems.empty());
    for (const auto& v : s.all()) CHECK(v.source == "gsv");
  }
  CHECK(stored >= 4);
  CHECK(images1 == stored);  // every image fetched is stored
  const json p1 = readJson(root / "run1" / "summary.json")["provider"];
  CHECK(p1["views_stored"].get<std::int64_t>() == stored);
  CHECK(p1["failed"] == 0);

  // The second replay over the same road: everything is stored, the service is asked nothing.
  const RunResult r2 = runSafedrive(shellJoin(replayAgainst(d, root / "run2", store.string(), base)));
  INFO(r2.output);
  REQUIRE(r2.exit_code == 0);
  CHECK(fake.imageRequests() == images1);
  CHECK(fake.metadata == metadata1);
  for (const auto& [view, n] : fake.images) {
    CAPTURE(view);
    CHECK(n == 1);
  }
  const json p2 = readJson(root / "run2" / "summary.json")["provider"];
  CHECK(p2["asked"] == 0);
  CHECK(p2["views_stored"] == 0);
  CHECK(p2["covered"].get<int>() > 0);
  CHECK(ImageryStore(store.string()).count() == stored);

  // The fetched views are used: frames relocalize against them. Lane F1 against the truth beside the
  // drive's own database folder (a clear frame every 2 m), measured in the same run.
  const int reloc1 = relocalizedFrames(root / "run1"), reloc2 = relocalizedFrames(root / "run2");
  CHECK(reloc2 >= 8);
  const RunResult rf = runSafedrive(shellJoin(d.replayArgs(root / "folder")));
  REQUIRE_MESSAGE(rf.exit_code == 0, rf.output);
  const sim::TruthSet truth = sim::TruthSet::load(d.dir.string());
  const RunF1 f1 = meanLaneF1(truth, root / "run1", readJsonl(root / "run1" / "frames.jsonl"));
  const RunF1 f2 = meanLaneF1(truth, root / "run2", readJsonl(root / "run2" / "frames.jsonl"));
  const RunF1 ff = meanLaneF1(truth, root / "folder", readJsonl(root / "folder" / "frames.jsonl"));
  MESSAGE("store in front of Street View, 24 frames: " << stored << " views fetched (" << metadata1
                                                       << " metadata requests); relocalized " << reloc1
                                                       << " (filling) / " << reloc2 << " (filled) / "
                                                       << relocalizedFrames(root / "folder") << " (folder)");
  MESSAGE("lane F1 @3px/@5px: filling " << f1.at3 << "/" << f1.at5 << ", filled " << f2.at3 << "/" << f2.at5
                                        << ", folder of the clear drive " << ff.at3 << "/" << ff.at5);

  // The key is in no output and no file the runs left.
  checkSecretNowhere(kKey, {r1.output, r2.output}, root);
  fs::remove_all(root);
}

TEST_CASE(
    "replay: a store in front of Mapillary: each image fetched once across two replays, the token nowhere") {
  EnvVar tok("SAFEDRIVE_MAPILLARY_TOKEN", kMapillaryToken);
  const Drive d = makeWornDrive("store-fetch-mly", 24);
  const fs::path root = d.dir.parent_path();
  DriveMapillary fake(d.dir);
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  fake.base = server.base();
  const fs::path store = root / "mly.sqlite";

  const RunResult r1 =
      runSafedrive(shellJoin(replayAgainst(d, root / "run1", store.string(), server.base(), "mapillary")));
  INFO(r1.output);
  REQUIRE(r1.exit_code == 0);
  const int thumbs1 = fake.thumbRequests(), searches1 = fake.searches;
  std::int64_t stored = 0;
  {
    ImageryStore s(store.string());
    stored = s.count();
    CHECK(s.check().problems.empty());
    for (const auto& v : s.all()) {
      CHECK(v.source == "mapillary");
      CHECK(v.source_key.find("expiring") == std::string::npos);  // the image id, never the expiring URL
      CHECK(v.width == 640);
    }
  }
  CHECK(stored >= 3);
  CHECK(thumbs1 == stored);  // every image fetched is stored
  const json p1 = readJson(root / "run1" / "summary.json")["provider"];
  CHECK(p1["views_stored"].get<std::int64_t>() == stored);
  CHECK(p1["failed"] == 0);

  const RunResult r2 =
      runSafedrive(shellJoin(replayAgainst(d, root / "run2", store.string(), server.base(), "mapillary")));
  INFO(r2.output);
  REQUIRE(r2.exit_code == 0);
  CHECK(fake.thumbRequests() == thumbs1);
  CHECK(fake.searches == searches1);
  for (const auto& [id, n] : fake.thumbs) {
    CAPTURE(id);
    CHECK(n == 1);
  }
  const json p2 = readJson(root / "run2" / "summary.json")["provider"];
  CHECK(p2["asked"] == 0);
  CHECK(p2["views_stored"] == 0);

  // The stored images are used: the second replay relocalizes against them.
  const int reloc2 = relocalizedFrames(root / "run2");
  CHECK(reloc2 >= 8);
  const sim::TruthSet truth = sim::TruthSet::load(d.dir.string());
  const RunF1 f2 = meanLaneF1(truth, root / "run2", readJsonl(root / "run2" / "frames.jsonl"));
  MESSAGE("store in front of Mapillary, 24 frames: " << stored << " images fetched (" << searches1
                                                     << " searches); filled: relocalized " << reloc2
                                                     << ", lane F1 @3px/@5px " << f2.at3 << "/" << f2.at5);

  checkSecretNowhere(kMapillaryToken, {r1.output, r2.output}, root);
  fs::remove_all(root);
}

TEST_CASE("replay: a dead Street View is one clear message, the run goes on without imagery") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  const Drive d = makeWornDrive("store-fetch-dead", 12);
  const fs::path root = d.dir.parent_path();
  DriveStreetView fake(d.dir);
  fake.down = true;
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  const std::string base = server.base() + "/maps/api/streetview";
  const RunResult r =
      runSafedrive(shellJoin(replayAgainst(d, root / "run", (root / "s.sqlite").string(), base)));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  // The service named with its URL, what failed, and what it means for the frames; never the key.
  CHECK(r.output.find("Street View (" + base + ")") != std::string::npos);
  CHECK(r.output.find("HTTP 500") != std::string::npos);
  CHECK(r.output.find("no imagery") != std::string::npos);
  CHECK(r.output.find(kKey) == std::string::npos);
  CHECK(r.output.find(HttpClient::escape(kKey)) == std::string::npos);
  // The frames went on: all processed, none relocalized; the asking paused after the failures in a row.
  const auto lines = readJsonl(root / "run" / "frames.jsonl");
  CHECK(lines.size() == 12);
  CHECK(relocalizedFrames(root / "run") == 0);
  const json p = readJson(root / "run" / "summary.json")["provider"];
  CHECK(p["failed"].get<int>() >= 1);
  CHECK(p["failed"].get<int>() <= 3);  // max_consecutive_failures, then paused
  CHECK(p["views_stored"] == 0);
  fs::remove_all(root);
}

TEST_CASE("provider config: the service is checked, a folder or a missing key is a clear error") {
  CHECK(loadConfig("").provider.service == "none");
  CHECK(projectConfig("paper").provider.service == "none");  // the paper's config: no network
  CHECK(errorOf([] { loadConfig("", {"provider.service=bing"}); }).find("none, gsv or mapillary") !=
        std::string::npos);
  CHECK(errorOf([] { loadConfig("", {"provider.fill_distance_m=0"}); }).find("fill_distance_m") !=
        std::string::npos);
  CHECK(errorOf([] { loadConfig("", {"provider.key=abc"}); }).find("key") != std::string::npos);
  const fs::path dir = tempDir("provider-cfg");
  const SafeDriveConfig gsv = loadConfig("", {"provider.service=gsv"});
  // A folder cannot be filled.
  CHECK(errorOf([&] { openDatabase(dir.string(), gsv); }).find("must name a .sqlite store") !=
        std::string::npos);
  // No key: the variable is named and no store is created; without a service a missing store is an error.
  ::unsetenv("SAFEDRIVE_GSV_KEY");
  CHECK(errorOf([&] { openDatabase((dir / "s.sqlite").string(), gsv); }).find("SAFEDRIVE_GSV_KEY") !=
        std::string::npos);
  CHECK_FALSE(fs::exists(dir / "s.sqlite"));
  CHECK(errorOf([&] { openDatabase((dir / "none.sqlite").string(), loadConfig("")); }) != "");
}
