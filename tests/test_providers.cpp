// The network imagery providers against a local HTTP server that each test starts on 127.0.0.1 (a free
// port, listening before the first request: no sleep, no readiness poll), speaking the Street View Static
// API's and Mapillary v4's request and response formats (../shared/reference/formats.md) and serving renders
// of the synthetic world: success paths, every Street View status, 403, 429, 500, a timeout, a truncated
// JPEG, a header claiming 20000x20000, URL signing, and no key or token in anything the program leaves.
#include <doctest/doctest.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <set>

#include "core/camera.h"
#include "core/geodesy.h"
#include "core/trace.h"
#include "http_test_server.h"
#include "io/imagery_store.h"
#include "io/mapillary_provider.h"
#include "io/streetview_provider.h"
#include "sim/renderer.h"
#include "sim/scene.h"
#include "sim/world.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

const char* const kKey = "AIzaTESTKEY-9f3c1d7e5b2a4680";
const char* const kToken = "MLY|4242|TESTTOKEN0123456789abcdef";

std::shared_ptr<const sim::World> world() {
  static auto w = std::make_shared<const sim::World>(sim::WorldOptions{}, 1);
  return w;
}

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

std::string jpegOf(const cv::Mat& img) {
  std::vector<unsigned char> buf;
  REQUIRE(cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, 90}));
  return std::string(buf.begin(), buf.end());
}

// A JPEG whose SOF header claims 20000x20000 (the rest is a small real image).
std::string hugeHeaderJpeg(std::string j) {
  for (std::size_t i = 2; i + 9 < j.size(); ++i) {
    const auto m = static_cast<unsigned char>(j[i + 1]);
    if (static_cast<unsigned char>(j[i]) == 0xFF && (m == 0xC0 || m == 0xC1 || m == 0xC2)) {
      j[i + 5] = static_cast<char>(20000 >> 8);
      j[i + 6] = static_cast<char>(20000 & 255);
      j[i + 7] = static_cast<char>(20000 >> 8);
      j[i + 8] = static_cast<char>(20000 & 255);
      return j;
    }
  }
  FAIL("no SOF marker in the JPEG");
  return j;
}

// The pose of the car at station s along the synthetic road.
GeoPose carAt(double s) { return world()->poseOnRoad(s, -1.75, 1.4, 0, 0, 0); }

// A panorama of the fake service every 10 m along the road (pano "sim-K" at station 10 K, 2.5 m up).
constexpr double kPanoSpacing = 10;
GeoPose panoPose(int k) { return world()->poseOnRoad(kPanoSpacing * k, 0, 2.5, 0, 0, 0); }

HttpTestReply jsonReply(const nlohmann::json& j, int status = 200) {
  HttpTestReply r;
  r.status = status;
  r.body = j.dump();
  return r;
}

// The Street View Static API (metadata and image) over the synthetic world. `inject` may answer a request
// first (errors); it sees the request and how many requests of its path came before.
struct FakeStreetView {
  std::string path = "/maps/api/streetview";
  std::string key = kKey;
  double radius_limit_m = 60;  // no panorama beyond this (the road's ends): ZERO_RESULTS
  std::function<std::optional<HttpTestReply>(const HttpTestRequest&, int)> inject;
  sim::Scene scene{world(), 3};
  sim::Renderer renderer{scene};
  std::mutex mu;
  std::map<std::string, int> seen;            // path -> requests so far
  std::map<std::string, std::string> served;  // pano|heading|... -> JPEG bytes served

  void reset() {
    std::lock_guard<std::mutex> lock(mu);
    seen.clear();
  }

  HttpTestReply operator()(const HttpTestRequest& q) {
    int n;
    {
      std::lock_guard<std::mutex> lock(mu);
      n = seen[q.path]++;
    }
    if (inject)
      if (auto r = inject(q, n)) return *r;
    if (q.path != path && q.path != path + "/metadata") return jsonReply({{"error", "no such path"}}, 404);
    const auto k = q.params.find("key");
    if (k == q.params.end() || k->second != key)
      return jsonReply({{"status", "REQUEST_DENIED"},
                        {"error_message", "The provided API key is invalid (request " + q.target + ")"}});
    if (q.path == path + "/metadata") {
      double lat = 0, lon = 0;
      if (std::sscanf(q.params.at("location").c_str(), "%lf,%lf", &lat, &lon) != 2)
        return jsonReply({{"status", "INVALID_REQUEST"}});
      int best = -1;
      double best_d = 1e9;
      for (int i = 0; kPanoSpacing * i <= world()->road().length(); ++i) {
        const GeoPose p = panoPose(i);
        const double d = distanceM(lat, lon, p.lat_deg, p.lon_deg);
        if (d < best_d) best_d = d, best = i;
      }
      if (best < 0 || best_d > std::min(radius_limit_m, std::stod(q.params.at("radius"))))
        return jsonReply({{"status", "ZERO_RESULTS"}});
      const GeoPose p = panoPose(best);
      return jsonReply({{"status", "OK"},
                        {"pano_id", "sim-" + std::to_string(best)},
                        {"location", {{"lat", p.lat_deg}, {"lng", p.lon_deg}}},
                        {"date", "2025-06"},
                        {"copyright", "(c) SafeDrive synthetic world"}});
    }
    int w = 0, h = 0, k_pano = -1;
    if (std::sscanf(q.params.at("size").c_str(), "%dx%d", &w, &h) != 2)
      return jsonReply({{"error", "size"}}, 400);
    CHECK(w <= 640);
    CHECK(h <= 640);
    CHECK(q.params.at("return_error_code") == "true");
    if (std::sscanf(q.params.at("pano").c_str(), "sim-%d", &k_pano) != 1)
      return jsonReply({{"error", "pano"}}, 404);
    GeoPose pose = panoPose(k_pano);
    pose.heading_deg = std::stod(q.params.at("heading"));
    pose.pitch_deg = std::stod(q.params.at("pitch"));
    const double fov = std::stod(q.params.at("fov"));
    const cv::Mat img =
        renderer.render(pose, CameraIntrinsics::fromFov(fov, w, h), sim::ConditionOptions{}, 0).image;
    HttpTestReply r;
    r.content_type = "image/jpeg";
    r.body = jpegOf(img);
    std::lock_guard<std::mutex> lock(mu);
    served[q.params.at("pano") + " " + q.params.at("heading")] = r.body;
    return r;
  }
};

struct EnvVar {
  std::string name;
  EnvVar(std::string n, const std::string& v) : name(std::move(n)) { ::setenv(name.c_str(), v.c_str(), 1); }
  ~EnvVar() { ::unsetenv(name.c_str()); }
};

StreetViewOptions gsvOptions(const HttpTestServer& s) {
  StreetViewOptions o;
  o.base_url = s.base() + "/maps/api/streetview";
  o.total_timeout_s = 5;
  o.connect_timeout_s = 2;
  o.retries = 2;
  o.backoff_s = 0.01;
  o.backoff_max_s = 0.05;
  return o;
}

ProviderRequest requestAt(double station, int width = 160, int height = 120) {
  const GeoPose p = carAt(station);
  ProviderRequest r;
  r.lat_deg = p.lat_deg;
  r.lon_deg = p.lon_deg;
  r.heading_deg = p.heading_deg;
  r.fov_deg = 60;
  r.width = width;
  r.height = height;
  return r;
}

// Fails naming where when `secret` occurs in `text`.
void checkNoSecret(const std::string& text, const std::string& where, const std::string& secret = kKey) {
  INFO(where);
  CHECK(text.find(secret) == std::string::npos);
  CHECK(text.find(HttpClient::escape(secret)) == std::string::npos);
}

// Every file under dir, read and checked.
int checkNoSecretInFiles(const fs::path& dir, const std::string& secret = kKey) {
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) {
      checkNoSecret(readAll(e.path()), e.path().string(), secret);
      ++files;
    }
  return files;
}

// A GPX track (no time, no course: the plain 1.1 core) along the road from station s0 to s1.
fs::path writeGpxRoute(const fs::path& dir, double s0, double s1, double step) {
  const fs::path p = dir / "route.gpx";
  std::ofstream f(p);
  f << "<?xml version=\"1.0\"?>\n<gpx version=\"1.1\" creator=\"test\">\n<trk><trkseg>\n";
  for (double s = s0; s <= s1 + 1e-9; s += step) {
    const GeoPose g = carAt(s);
    char line[160];
    std::snprintf(line, sizeof line, "<trkpt lat=\"%.8f\" lon=\"%.8f\"><ele>0</ele></trkpt>\n", g.lat_deg,
                  g.lon_deg);
    f << line;
  }
  f << "</trkseg></trk>\n</gpx>\n";
  return p;
}

// An independent HMAC-SHA1 check of a signed target: the secret decoded here, the digest by OpenSSL's
// one-shot HMAC() (not the provider's code path), the signature re-encoded here.
bool signatureValid(const std::string& target, const std::string& secret_b64) {
  const std::size_t at = target.find("&signature=");
  if (at == std::string::npos) return false;
  const std::string signed_part = target.substr(0, at), sig = target.substr(at + 11);
  std::string std_secret = secret_b64;
  for (char& c : std_secret) c = c == '-' ? '+' : c == '_' ? '/' : c;
  unsigned char key[128];
  const int kn = EVP_DecodeBlock(key, reinterpret_cast<const unsigned char*>(std_secret.data()),
                                 static_cast<int>(std_secret.size()));
  int pad = 0;
  for (auto it = std_secret.rbegin(); it != std_secret.rend() && *it == '='; ++it) ++pad;
  unsigned char md[20];
  unsigned int len = 0;
  HMAC(EVP_sha1(), key, kn - pad, reinterpret_cast<const unsigned char*>(signed_part.data()),
       signed_part.size(), md, &len);
  unsigned char b64[64];
  const int bn = EVP_EncodeBlock(b64, md, static_cast<int>(len));
  std::string expect(reinterpret_cast<char*>(b64), static_cast<std::size_t>(bn));
  for (char& c : expect) c = c == '+' ? '-' : c == '/' ? '_' : c;
  return expect == sig;
}

}  // namespace

TEST_CASE("URL signing: Google's published example, and python3's hmac on other inputs") {
  // developers.google.com/maps/documentation/maps-static/digital-signature (the worked example).
  CHECK(signGoogleUrl("/maps/api/geocode/json?address=New+York&client=clientID",
                      "vNIXE0xscrmjlyV-12Nj_BvUPaw=") == "chaRF2hTJKOScPr-RQCEhZbSzIE=");
  // Other secrets and messages, computed by Python's hmac module at test time (an implementation of its own).
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"/maps/api/streetview?size=640x480&pano=abc_DEF-1&heading=92.5&pitch=0.0&fov=60.0&key=K",
       "c2VjcmV0LWtleS0xMjM0NTY3OA=="},
      {"/maps/api/streetview/metadata?location=48.1234567,11.7654321&radius=50&source=outdoor&key=AIza",
       "_-_-AAECAwQFBgcICQoLDA0ODxAREhM="},
  };
  for (const auto& [msg, secret] : cases) {
    const std::string cmd =
        "python3 -c \"import base64,hashlib,hmac,sys; "
        "print(base64.urlsafe_b64encode(hmac.new(base64.urlsafe_b64decode(sys.argv[1]),"
        " sys.argv[2].encode(), hashlib.sha1).digest()).decode())\" '" +
        secret + "' '" + msg + "'";
    FILE* p = ::popen(cmd.c_str(), "r");
    REQUIRE_MESSAGE(p != nullptr, "cannot run python3");
    char out[128] = {0};
    const bool got = std::fgets(out, sizeof out, p) != nullptr;
    const int rc = ::pclose(p);
    REQUIRE_MESSAGE((got && rc == 0),
                    "python3 (needed for the independent HMAC-SHA1 vector) failed: " << cmd);
    std::string expect(out);
    while (!expect.empty() && (expect.back() == '\n' || expect.back() == '\r')) expect.pop_back();
    CHECK(signGoogleUrl(msg, secret) == expect);
  }
  CHECK(base64UrlDecode(base64UrlEncode(std::string("\xfb\xff\x00\x01", 4))) ==
        std::string("\xfb\xff\x00\x01", 4));
  CHECK(errorOf([] { signGoogleUrl("/x", "not base64 !"); }).find("not URL-safe base64") !=
        std::string::npos);
}

TEST_CASE("Street View: no key in the environment is a clear error naming the variable") {
  ::unsetenv("SAFEDRIVE_GSV_KEY");
  const std::string e = errorOf([] { StreetViewProvider p; });
  CHECK(e.find("SAFEDRIVE_GSV_KEY") != std::string::npos);
}

TEST_CASE("Street View: metadata first, then the image at the live camera's fov, each view fetched once") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  StreetViewProvider p(gsvOptions(server));
  const fs::path dir = tempDir("gsv_once");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);

  // Stations 20, 20.5 and 21 m: the nearest panorama of all three is sim-2, looking the same way.
  for (double s : {20.0, 20.5, 21.0, 40.0}) {
    const FetchOutcome o = p.fetchInto(requestAt(s), store);
    INFO(o.message);
    CHECK((o.status == FetchStatus::kStored || o.status == FetchStatus::kAlready));
  }
  CHECK(server.count("/maps/api/streetview/metadata") == 4);
  CHECK(server.count("/maps/api/streetview") == 2);  // sim-2 once, sim-4 once
  REQUIRE(store.count() == 2);

  // The image request: pano from the metadata, the live camera's aspect at its size, fov 60, snapped heading.
  std::vector<std::string> images;
  for (const auto& t : server.targets())
    if (t.rfind("/maps/api/streetview?", 0) == 0) images.push_back(t);
  REQUIRE(images.size() == 2);
  CHECK(images[0].find("size=160x120") != std::string::npos);
  CHECK(images[0].find("pano=sim-2") != std::string::npos);
  CHECK(images[0].find("fov=60.0") != std::string::npos);
  CHECK(images[0].find("pitch=0.0") != std::string::npos);
  CHECK(images[0].find(std::string("key=") + kKey) != std::string::npos);  // the service does get the key

  const auto views = store.all();
  const GeoPose pano2 = panoPose(2);
  const StoredView v = *store.get(views[0].id);
  CHECK(v.source == "gsv");
  CHECK(v.source_key.rfind("sim-2 h=", 0) == 0);
  CHECK(v.licence == "(c) SafeDrive synthetic world");
  CHECK(v.captured_at_ms == 1748736000000LL);  // 2025-06-01T00:00:00Z
  CHECK(v.lat_deg == doctest::Approx(pano2.lat_deg).epsilon(1e-12));
  CHECK(v.lon_deg == doctest::Approx(pano2.lon_deg).epsilon(1e-12));
  CHECK(v.fov_deg == doctest::Approx(60));
  CHECK(v.width == 160);
  CHECK(v.height == 120);
  CHECK(std::fmod(v.heading_deg, 5.0) == doctest::Approx(0).epsilon(1e-9));
  CHECK(std::abs(wrap180(v.heading_deg - carAt(20).heading_deg)) <= 2.5);
  char hk[64];
  std::snprintf(hk, sizeof hk, "sim-2 %.1f", v.heading_deg);
  CHECK(v.jpeg == fake.served.at(hk));  // the bytes as served

  // A second pass over the same points: metadata again (free), no image.
  const long long images_before = p.imageRequests();
  for (double s : {20.0, 40.0}) CHECK(p.fetchInto(requestAt(s), store).status == FetchStatus::kAlready);
  CHECK(p.imageRequests() == images_before);
  CHECK(server.count("/maps/api/streetview") == 2);

  // A live camera larger than the API allows: at most 640 per side, its aspect kept.
  CHECK(p.fetchInto(requestAt(60, 1280, 720), store).status == FetchStatus::kStored);
  CHECK(server.targets().back().find("size=640x360") != std::string::npos);
}

TEST_CASE("Street View: every status is a clear outcome: OVER_QUERY_LIMIT and 5xx retried with backoff") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  std::string status;
  fake.inject = [&](const HttpTestRequest& q, int) -> std::optional<HttpTestReply> {
    if (q.path.find("/metadata") != std::string::npos && !status.empty())
      return jsonReply({{"status", status}});
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  StreetViewOptions o = gsvOptions(server);
  StreetViewProvider p(o);
  const fs::path dir = tempDir("gsv_status");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);

  struct Case {
    const char* status;
    FetchStatus expect;
    const char* says;
    int metadata_requests;
  };
  const Case cases[] = {{"ZERO_RESULTS", FetchStatus::kNoImagery, "no Street View panorama within 50 m", 1},
                        {"NOT_FOUND", FetchStatus::kNoImagery, "NOT_FOUND", 1},
                        {"REQUEST_DENIED", FetchStatus::kDenied, "SAFEDRIVE_GSV_KEY", 1},
                        {"OVER_QUERY_LIMIT", FetchStatus::kOverQuota, "quota", 1 + o.retries},
                        {"INVALID_REQUEST", FetchStatus::kFailed, "INVALID_REQUEST", 1},
                        {"UNKNOWN_ERROR", FetchStatus::kFailed, "UNKNOWN_ERROR", 1 + o.retries}};
  for (const auto& c : cases) {
    status = c.status;
    const int before = server.count("/maps/api/streetview/metadata");
    const FetchOutcome r = p.fetchInto(requestAt(30), store);
    INFO(c.status << ": " << r.message);
    CHECK(r.status == c.expect);
    CHECK(r.message.find(c.says) != std::string::npos);
    CHECK(r.message.find(c.status) != std::string::npos);
    CHECK(server.count("/maps/api/streetview/metadata") - before == c.metadata_requests);
    checkNoSecret(r.message, c.status);
  }
  status.clear();
  // The real service's ZERO_RESULTS: beyond the last panorama.
  fake.radius_limit_m = 5;
  const FetchOutcome far = p.fetchInto(requestAt(25), store);
  CHECK(far.status == FetchStatus::kNoImagery);
  CHECK(store.count() == 0);
  CHECK(server.count("/maps/api/streetview") == 0);  // no image asked for without a panorama
}

TEST_CASE(
    "Street View: 500 and 429 are retried, a 403 image is a refused key, a server that never stops "
    "failing is a failed point") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  int fail_first = 0, fail_status = 500;
  bool image_403 = false;
  fake.inject = [&](const HttpTestRequest& q, int n) -> std::optional<HttpTestReply> {
    if (q.path.find("/metadata") != std::string::npos && n < fail_first) {
      HttpTestReply r = jsonReply({{"error", "busy"}}, fail_status);
      if (fail_status == 429) r.headers.push_back({"Retry-After", "0"});
      return r;
    }
    if (q.path == "/maps/api/streetview" && image_403) return jsonReply({{"error", "forbidden"}}, 403);
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  const StreetViewOptions o = gsvOptions(server);  // 2 retries
  StreetViewProvider p(o);
  const fs::path dir = tempDir("gsv_retry");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);

  fail_first = 2;  // two 500s, then the answer
  FetchOutcome r = p.fetchInto(requestAt(20), store);
  CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
  CHECK(server.count("/maps/api/streetview/metadata") == 3);

  fake.reset();
  fail_status = 429;  // two 429s, then the answer
  r = p.fetchInto(requestAt(40), store);
  CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
  CHECK(server.count("/maps/api/streetview/metadata") == 6);

  fake.reset();
  fail_first = 100;  // never stops: 1 + 2 attempts
  fail_status = 500;
  r = p.fetchInto(requestAt(60), store);
  CHECK(r.status == FetchStatus::kFailed);
  CHECK(r.message.find("HTTP 500 (3 attempts)") != std::string::npos);
  CHECK(server.count("/maps/api/streetview/metadata") == 9);
  fake.reset();
  fail_status = 429;
  r = p.fetchInto(requestAt(60), store);
  CHECK(r.status == FetchStatus::kOverQuota);
  CHECK(r.message.find("429") != std::string::npos);

  fail_first = 0;
  image_403 = true;
  r = p.fetchInto(requestAt(60), store);
  CHECK(r.status == FetchStatus::kDenied);
  CHECK(r.message.find("HTTP 403") != std::string::npos);
  CHECK(r.message.find("SAFEDRIVE_GSV_KEY") != std::string::npos);
  CHECK(store.count() == 2);
}

TEST_CASE("Street View: a 429's Retry-After is waited for, a refused connection is a failed point") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  fake.inject = [&](const HttpTestRequest& q, int n) -> std::optional<HttpTestReply> {
    if (q.path.find("/metadata") == std::string::npos || n > 0) return std::nullopt;
    HttpTestReply r = jsonReply({{"error", "slow down"}}, 429);
    r.headers.push_back({"Retry-After", "1"});
    return r;
  };
  const fs::path dir = tempDir("gsv_retry_after");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);
  std::string closed_base;
  {
    HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
    StreetViewOptions o = gsvOptions(server);
    o.backoff_max_s = 2;  // the ceiling above the service's 1 s
    StreetViewProvider p(o);
    const auto t0 = std::chrono::steady_clock::now();
    const FetchOutcome r = p.fetchInto(requestAt(30), store);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
    CHECK(s >= 0.95);  // not the 0.01 s backoff
    CHECK(s < 1.9);
    closed_base = server.base();
  }
  StreetViewOptions o;
  o.base_url = closed_base + "/maps/api/streetview";  // the server is gone: connection refused
  o.retries = 1;
  o.backoff_s = 0.01;
  StreetViewProvider p(o);
  const FetchOutcome r = p.fetchInto(requestAt(40), store);
  CHECK(r.status == FetchStatus::kFailed);
  CHECK_MESSAGE(r.message.find("(2 attempts)") != std::string::npos, r.message);
  CHECK(p.requests() == 2);
}

TEST_CASE("route sampling: a point every M metres along the track, looking along it") {
  PoseLog log;
  log.source = "test";
  // 100 m north, then 50 m east (fixes 10 m and 25 m apart).
  for (int i = 0; i <= 10; ++i) {
    const LatLon p = destination(45.0, 7.0, 0, 10.0 * i);
    PoseSample f;
    f.t_s = i;
    f.lat_deg = p.lat_deg;
    f.lon_deg = p.lon_deg;
    log.samples.push_back(f);
  }
  const LatLon corner = destination(45.0, 7.0, 0, 100);
  for (int i = 1; i <= 2; ++i) {
    const LatLon p = destination(corner.lat_deg, corner.lon_deg, 90, 25.0 * i);
    PoseSample f;
    f.t_s = 10.0 + i;
    f.lat_deg = p.lat_deg;
    f.lon_deg = p.lon_deg;
    log.samples.push_back(f);
  }
  const auto pts = sampleRoute(log, 15);
  REQUIRE(pts.size() == 11);  // 0, 15, ..., 150 m
  for (std::size_t i = 0; i < pts.size(); ++i) {
    CAPTURE(i);
    const double along = 15.0 * i;
    if (along < 100) {
      CHECK(distanceM(45.0, 7.0, pts[i].lat_deg, pts[i].lon_deg) == doctest::Approx(along).epsilon(1e-6));
      CHECK(std::abs(wrap180(pts[i].heading_deg)) < 0.01);
    } else if (along > 100) {
      CHECK(distanceM(corner.lat_deg, corner.lon_deg, pts[i].lat_deg, pts[i].lon_deg) ==
            doctest::Approx(along - 100).epsilon(1e-6));
      CHECK(std::abs(wrap180(pts[i].heading_deg - 90)) < 0.01);
    }
  }
  CHECK(errorOf([&] { sampleRoute(log, 0); }).find("> 0") != std::string::npos);
}

TEST_CASE(
    "Street View: a timeout, a truncated JPEG and a 20000x20000 header are failed points, nothing stored") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  std::string mode;
  const std::string good = jpegOf(cv::Mat(120, 160, CV_8UC3, cv::Scalar(40, 120, 200)));
  fake.inject = [&](const HttpTestRequest& q, int) -> std::optional<HttpTestReply> {
    if (q.path != "/maps/api/streetview" || mode.empty()) return std::nullopt;
    HttpTestReply r;
    r.content_type = "image/jpeg";
    if (mode == "hang") r.hang = true;
    if (mode == "truncated") r.body = good.substr(0, good.size() / 2);
    if (mode == "huge") r.body = hugeHeaderJpeg(good);
    if (mode == "html") r.body = "<html>grey</html>";
    return r;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  StreetViewOptions o = gsvOptions(server);
  o.total_timeout_s = 0.3;
  o.retries = 1;
  StreetViewProvider p(o);
  const fs::path dir = tempDir("gsv_bad");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);

  mode = "hang";
  const auto t0 = std::chrono::steady_clock::now();
  FetchOutcome r = p.fetchInto(requestAt(30), store);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  CHECK(r.status == FetchStatus::kFailed);
  CHECK_MESSAGE(r.message.find("imed out") != std::string::npos, r.message);
  CHECK(r.message.find("(2 attempts)") != std::string::npos);
  CHECK(s < 3.0);
  CHECK(server.count("/maps/api/streetview") == 2);

  mode = "truncated";
  r = p.fetchInto(requestAt(30), store);
  CHECK(r.status == FetchStatus::kFailed);
  CHECK_MESSAGE(r.message.find("truncated") != std::string::npos, r.message);

  mode = "huge";
  r = p.fetchInto(requestAt(30), store);
  CHECK(r.status == FetchStatus::kFailed);
  CHECK_MESSAGE(r.message.find("claims 20000x20000") != std::string::npos, r.message);
  CHECK(r.message.find("not decoded") != std::string::npos);

  mode = "html";
  r = p.fetchInto(requestAt(30), store);
  CHECK(r.status == FetchStatus::kFailed);
  CHECK(r.message.find("no JPEG") != std::string::npos);
  CHECK(store.count() == 0);

  mode.clear();  // the same point once the service is well again
  r = p.fetchInto(requestAt(30), store);
  CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
  CHECK(store.count() == 1);
}

TEST_CASE("Street View: with a signing secret every request carries Google's signature") {
  const std::string secret = "dGhpcyBpcyBhIHNlY3JldCBmb3IgdGVzdHM_LT0-";  // URL-safe alphabet, no padding
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  EnvVar sec("SAFEDRIVE_GSV_SECRET", secret);
  FakeStreetView fake;
  int bad = 0;
  fake.inject = [&](const HttpTestRequest& q, int) -> std::optional<HttpTestReply> {
    if (!signatureValid(q.target, secret)) {
      ++bad;
      return jsonReply({{"status", "REQUEST_DENIED"}, {"error_message", "signature"}});
    }
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  StreetViewProvider p(gsvOptions(server));
  const fs::path dir = tempDir("gsv_sign");
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);
  const FetchOutcome r = p.fetchInto(requestAt(30), store);
  CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
  CHECK(bad == 0);
  CHECK(server.count("/maps/api/streetview") == 1);
  CHECK(p.shown(p.url("/metadata", "location=1,2")).find(kKey) == std::string::npos);

  // A request signed with another secret is refused by the (fake) service: the check above can fail.
  CHECK_FALSE(
      signatureValid("/maps/api/streetview/metadata?location=1,2&key=K&signature=" +
                         signGoogleUrl("/maps/api/streetview/metadata?location=1,2&key=K", "b3RoZXI="),
                     secret));
}

TEST_CASE("Street View: the key is in no message, trace event, stored field or file") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  EnvVar sec("SAFEDRIVE_GSV_SECRET", "c2VjcmV0LWtleS0xMjM0NTY3OA==");
  FakeStreetView fake;
  int n_req = 0;
  fake.inject = [&](const HttpTestRequest& q, int) -> std::optional<HttpTestReply> {
    ++n_req;
    // Errors that quote the request back, as real services do.
    if (n_req % 4 == 1)
      return jsonReply({{"status", "REQUEST_DENIED"}, {"error_message", "bad key " + q.target}});
    if (n_req % 4 == 2) return jsonReply({{"error", q.target}}, 500);
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  const fs::path dir = tempDir("gsv_leak");
  Trace::global().enable();
  std::string messages;
  {
    StreetViewOptions o = gsvOptions(server);
    o.retries = 0;
    StreetViewProvider p(o);
    ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);
    for (double s = 10; s <= 70; s += 10) messages += p.fetchInto(requestAt(s), store).message + "\n";
    messages += p.shown(p.url("", "size=1x1"));
    CHECK(store.count() > 0);
    for (const auto& v : store.all()) checkNoSecret(v.source_key + v.licence + v.source, "stored fields");
  }
  Trace::global().disable();
  const std::string trace = Trace::global().dump();
  Trace::global().clear();
  CHECK(trace.find("gsv metadata") != std::string::npos);  // the trace did record the requests
  CHECK(messages.find("bad key") != std::string::npos);    // and the service's quoting message was shown
  checkNoSecret(messages, "messages");
  checkNoSecret(trace, "trace");
  checkNoSecret(trace, "trace (secret)", "c2VjcmV0LWtleS0xMjM0NTY3OA==");
  CHECK(checkNoSecretInFiles(dir) >= 1);
  bool key_sent = false;  // the test is meaningful: the key did travel to the service
  for (const auto& t : server.targets()) key_sent |= t.find(kKey) != std::string::npos;
  CHECK(key_sent);
}

TEST_CASE("db fetch-gsv fills a store along a GPX route once, failures are counted, nothing fetched fails") {
  EnvVar key("SAFEDRIVE_GSV_KEY", kKey);
  FakeStreetView fake;
  std::string mode;
  fake.inject = [&](const HttpTestRequest& q, int) -> std::optional<HttpTestReply> {
    if (mode == "image500" && q.path == "/maps/api/streetview") return jsonReply({{"error", "down"}}, 500);
    if (mode == "odd500" && q.path == "/maps/api/streetview" &&
        q.params.at("pano").find_first_of("13579") != std::string::npos)
      return jsonReply({{"error", "down"}}, 500);
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  const fs::path dir = tempDir("fetch_gsv");
  const fs::path route = writeGpxRoute(dir, 10, 75, 5);
  const fs::path store = dir / "out" / "gsv.sqlite";
  auto run = [&](const fs::path& out, const std::string& extra = "") {
    return runSafedrive(shellJoin({"db",
                                   "fetch-gsv",
                                   "--route",
                                   route.string(),
                                   "--out",
                                   out.string(),
                                   "--every-m",
                                   "10",
                                   "--width",
                                   "160",
                                   "--height",
                                   "120",
                                   "--no-progress",
                                   "--base-url",
                                   server.base() + "/maps/api/streetview",
                                   "--set",
                                   "streetview.retries=2",
                                   "--set",
                                   "streetview.backoff_s=0.01",
                                   "--set",
                                   "streetview.backoff_max_s=0.02"}) +
                        extra);
  };
  RunResult r = run(store);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK(r.output.find("7 route points: 7 views stored") != std::string::npos);
  const int images = server.count("/maps/api/streetview");
  CHECK(images == 7);
  {
    ImageryStore s(store.string());
    CHECK(s.count() == 7);
    CHECK(s.check().problems.empty());
  }
  // Again: everything is stored, no image requested.
  r = run(store);
  CHECK(r.exit_code == 0);
  CHECK(r.output.find("0 views stored, 7 already stored") != std::string::npos);
  CHECK(server.count("/maps/api/streetview") == images);

  // Every other panorama's image fails: counted, reported, not fatal.
  mode = "odd500";
  r = run(dir / "partial.sqlite");
  CHECK(r.exit_code == 0);
  CHECK(r.output.find("3 views stored") != std::string::npos);  // sim-2, 4, 6
  CHECK(r.output.find("4 failed") != std::string::npos);        // sim-1, 3, 5, 7
  CHECK(r.output.find("HTTP 500 (3 attempts)") != std::string::npos);

  // All fail: a non-zero exit that says so.
  mode = "image500";
  r = run(dir / "none.sqlite");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("nothing could be fetched") != std::string::npos);
  CHECK(r.output.find("7 failed") != std::string::npos);

  // A refused key stops at the first point.
  mode.clear();
  fake.key = "another key";
  const int meta = server.count("/maps/api/streetview/metadata");
  r = run(dir / "denied.sqlite");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("REQUEST_DENIED") != std::string::npos);
  CHECK(r.output.find("6 not tried") != std::string::npos);
  CHECK(server.count("/maps/api/streetview/metadata") == meta + 1);

  // No key printed anywhere, no key in any file the runs left.
  checkNoSecret(r.output, "output");
  fake.key = kKey;
  r = run(store);
  checkNoSecret(r.output, "output");
  CHECK(checkNoSecretInFiles(dir) >= 4);
}

// ---- Mapillary ----------------------------------------------------------------------------------------

namespace {

// Mapillary v4 over the synthetic world: an image every 5 m along the road looking along it (camera
// parameters given, or not for every fifth), and a panorama every 20 m.
struct FakeMapillary {
  std::string token = kToken;
  std::string base;  // the server's, for the thumbnail URLs
  sim::Scene scene{world(), 4};
  sim::Renderer renderer{scene};
  std::function<std::optional<HttpTestReply>(const HttpTestRequest&)> inject;
  // Paging as the Graph API does it: page_size results per answer, "paging": {"next": URL with the token and
  // an "after" cursor}; 0 = everything in one answer. next_origin replaces the link's scheme://host:port,
  // next_token = false leaves the token out of the link, next_repeats makes every link the first page's.
  int page_size = 0;
  std::string next_origin;
  bool next_token = true, next_repeats = false;

  struct Img {
    std::string id;
    GeoPose pose;
    bool pano = false, has_params = true;
  };
  std::vector<Img> images() const {
    std::vector<Img> out;
    for (int i = 0; 5.0 * i <= world()->road().length(); ++i) {
      Img im{"10" + std::to_string(i), world()->poseOnRoad(5.0 * i, 1.0, 1.5, 0, 0, 0), false, i != 3};
      out.push_back(im);
      if (i % 4 == 0)
        out.push_back({"90" + std::to_string(i), world()->poseOnRoad(5.0 * i, 0, 2.0, 0, 0, 0), true, false});
    }
    return out;
  }

  HttpTestReply operator()(const HttpTestRequest& q) {
    if (inject)
      if (auto r = inject(q)) return *r;
    if (q.path == "/images") {
      if (!q.params.count("access_token") || q.params.at("access_token") != token)
        return jsonReply({{"error", {{"message", "Invalid OAuth access token."}, {"code", 190}}}}, 401);
      double x0, y0, x1, y1;
      if (std::sscanf(q.params.at("bbox").c_str(), "%lf,%lf,%lf,%lf", &x0, &y0, &x1, &y1) != 4)
        return jsonReply({{"error", "bbox"}}, 400);
      CHECK(q.params.at("fields").find("thumb_1024_url") != std::string::npos);
      nlohmann::json data = nlohmann::json::array();
      // In reverse station order: with paging, the nearest images are not on the first page.
      std::vector<Img> all = images();
      std::reverse(all.begin(), all.end());
      const int after = q.params.count("after") ? std::stoi(q.params.at("after")) : 0;
      int index = -1;
      bool more = false;
      for (const auto& im : all) {
        if (im.pose.lon_deg < x0 || im.pose.lon_deg > x1 || im.pose.lat_deg < y0 || im.pose.lat_deg > y1)
          continue;
        ++index;
        if (page_size > 0 && (index < after || index >= after + page_size)) {
          more |= index >= after + page_size;
          continue;
        }
        nlohmann::json j = {
            {"id", im.id},
            {"computed_geometry", {{"type", "Point"}, {"coordinates", {im.pose.lon_deg, im.pose.lat_deg}}}},
            {"computed_compass_angle", im.pose.heading_deg},
            {"captured_at", 1700000000000LL},
            {"is_pano", im.pano},
            {"thumb_1024_url", base + "/thumb/" + im.id + "?stp=expiring&oh=abc"}};
        if (im.has_params) j["camera_parameters"] = {0.8, 0.0, 0.0};  // focal 0.8 x the larger side
        data.push_back(j);
      }
      nlohmann::json answer = {{"data", data}};
      if (more) {
        std::string link = (next_origin.empty() ? base : next_origin) + "/images?";
        if (next_token) link += "access_token=" + HttpClient::escape(token) + "&";
        link += "bbox=" + q.params.at("bbox") + "&fields=" + q.params.at("fields") +
                "&after=" + std::to_string(next_repeats ? 0 : after + page_size);
        answer["paging"] = {{"cursors", {{"after", std::to_string(after + page_size)}}}, {"next", link}};
      }
      return jsonReply(answer);
    }
    if (q.path.rfind("/thumb/", 0) == 0) {
      const std::string id = q.path.substr(7);
      for (const auto& im : images())
        if (im.id == id) {
          HttpTestReply r;
          r.content_type = "image/jpeg";
          const double fov = 2 * std::atan(1 / (2 * 0.8)) * 180 / M_PI;
          r.body = jpegOf(im.pano ? renderer.renderPanorama(im.pose, 256, sim::ConditionOptions{}, 0).image
                                  : renderer
                                        .render(im.pose, CameraIntrinsics::fromFov(fov, 160, 120),
                                                sim::ConditionOptions{}, 0)
                                        .image);
          return r;
        }
    }
    return jsonReply({{"error", "not found"}}, 404);
  }
};

MapillaryOptions mlyOptions(const HttpTestServer& s) {
  MapillaryOptions o;
  o.base_url = s.base();
  o.retries = 1;
  o.backoff_s = 0.01;
  o.backoff_max_s = 0.02;
  return o;
}

}  // namespace

TEST_CASE("Mapillary: bbox search, the nearest images along the route stored with their bytes, each once") {
  EnvVar tok("SAFEDRIVE_MAPILLARY_TOKEN", kToken);
  FakeMapillary fake;
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  fake.base = server.base();
  MapillaryOptions o = mlyOptions(server);
  o.search_radius_m = 6;
  o.max_per_point = 2;
  MapillaryProvider p(o);
  const fs::path dir = tempDir("mly");
  Trace::global().enable();
  ImageryStore store((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);

  FetchOutcome r = p.fetchInto(requestAt(40), store);
  INFO(r.message);
  CHECK(r.status == FetchStatus::kStored);
  CHECK(r.stored == 2);
  CHECK(server.count("/images") == 1);
  const auto target = server.targets().front();
  CHECK(target.find("bbox=") != std::string::npos);
  CHECK(
      target.find("fields=id,computed_geometry,computed_compass_angle,captured_at,thumb_1024_url,is_pano") !=
      std::string::npos);
  bool pano = false;
  for (const auto& v0 : store.all()) {
    const StoredView v = *store.get(v0.id);
    CHECK(v.source == "mapillary");
    CHECK(v.licence.find("CC BY-SA") != std::string::npos);
    CHECK(v.captured_at_ms == 1700000000000LL);
    CHECK(distanceM(v.lat_deg, v.lon_deg, carAt(40).lat_deg, carAt(40).lon_deg) <= 6);
    CHECK(v.jpeg.size() > 1000);
    if (v.panorama) {
      pano = true;
      CHECK(v.width == 2 * v.height);
    } else {
      CHECK(v.fov_deg == doctest::Approx(2 * std::atan(1 / 1.6) * 180 / M_PI).epsilon(1e-6));
      CHECK(std::abs(wrap180(v.heading_deg - carAt(40).heading_deg)) < 5);
    }
    CHECK(v.source_key.find("expiring") == std::string::npos);  // the image id, never the URL
  }
  CHECK(pano);  // pano "908" at station 40 m

  // Again: the search is made, the images are not fetched again.
  const long long thumbs = p.imageRequests();
  r = p.fetchInto(requestAt(40), store);
  CHECK(r.status == FetchStatus::kAlready);
  CHECK(p.imageRequests() == thumbs);
  // An image without camera parameters is skipped (station 15 m: id 103), counted in the message.
  o.search_radius_m = 3;
  MapillaryProvider p2(o);
  r = p2.fetchInto(requestAt(15), store);
  CHECK(r.status == FetchStatus::kNoImagery);
  CHECK(r.message.find("1 without camera parameters") != std::string::npos);

  // A refused token.
  fake.token = "other";
  r = p.fetchInto(requestAt(60), store);
  CHECK(r.status == FetchStatus::kDenied);
  CHECK(r.message.find("SAFEDRIVE_MAPILLARY_TOKEN") != std::string::npos);
  Trace::global().disable();
  const std::string trace = Trace::global().dump();
  Trace::global().clear();
  CHECK(trace.find("mapillary search") != std::string::npos);
  checkNoSecret(trace, "trace", kToken);
  checkNoSecret(r.message, "message", kToken);
  checkNoSecretInFiles(dir, kToken);
}

TEST_CASE("Mapillary: paging.next is followed to the nearest images, never off the service's host") {
  EnvVar tok("SAFEDRIVE_MAPILLARY_TOKEN", kToken);
  FakeMapillary fake;
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  fake.base = server.base();
  const fs::path dir = tempDir("mly_paging");
  MapillaryOptions o = mlyOptions(server);
  o.search_radius_m = 12;  // station 40: images at 30..50 m (5 perspective + 2 panoramas in the box)
  o.max_per_point = 2;

  // Everything in one answer: the reference of what the nearest images are.
  std::set<std::string> nearest;
  {
    ImageryStore store((dir / "one.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryProvider p(o);
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    REQUIRE_MESSAGE(r.status == FetchStatus::kStored, r.message);
    CHECK(p.searchPages() == 1);
    for (const auto& v : store.all()) nearest.insert(v.source_key);
  }
  REQUIRE(nearest.size() == 2);

  // Two results a page, the nearest last: every page read (the token on each), the same images stored.
  fake.page_size = 2;
  const int before = server.count("/images");
  {
    ImageryStore store((dir / "paged.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryProvider p(o);
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    INFO(r.message);
    REQUIRE(r.status == FetchStatus::kStored);
    const int pages = server.count("/images") - before;
    CHECK(pages >= 3);
    CHECK(p.searchPages() == pages);
    std::set<std::string> got;
    for (const auto& v : store.all()) got.insert(v.source_key);
    CHECK(got == nearest);
    int with_cursor = 0;
    for (const auto& t : server.targets())
      if (t.rfind("/images?", 0) == 0 && t.find("after=") != std::string::npos) {
        ++with_cursor;
        CHECK(t.find(HttpClient::escape(kToken)) != std::string::npos);
      }
    CHECK(with_cursor == pages - 1);
  }

  // max_pages: the walk stops, the message says so, the first page's images are used.
  {
    ImageryStore store((dir / "capped.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryOptions c = o;
    c.max_pages = 1;
    MapillaryProvider p(c);
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    CHECK(p.searchPages() == 1);
    CHECK_MESSAGE(r.message.find("max_pages") != std::string::npos, r.message);
  }

  // A link without the token gets it; a link that repeats a page ends the walk.
  fake.next_token = false;
  {
    ImageryStore store((dir / "notoken.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryProvider p(o);
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    CHECK_MESSAGE(r.status == FetchStatus::kStored, r.message);
    std::set<std::string> got;
    for (const auto& v : store.all()) got.insert(v.source_key);
    CHECK(got == nearest);
  }
  fake.next_token = true;
  fake.next_repeats = true;
  {
    ImageryStore store((dir / "loop.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryProvider p(o);
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    CHECK(p.searchPages() == 2);  // the first page, its link (after=0 is another URL), then the repeat
    CHECK_MESSAGE(r.message.find("repeats an earlier page") != std::string::npos, r.message);
  }
  fake.next_repeats = false;

  // A link to another host (here "localhost": the same server under another name) is not followed.
  fake.next_origin = "http://localhost:" + std::to_string(server.port());
  {
    ImageryStore store((dir / "foreign.sqlite").string(), ImageryStore::Mode::kCreate);
    MapillaryProvider p(o);
    const int n0 = server.count("/images");
    const FetchOutcome r = p.fetchInto(requestAt(40), store);
    CHECK(server.count("/images") - n0 == 1);
    CHECK_MESSAGE(r.message.find("not followed") != std::string::npos, r.message);
    checkNoSecret(r.message, "message", kToken);
  }
  CHECK(urlOrigin("HTTPS://Graph.Mapillary.com:443/images?x=1") == "https://graph.mapillary.com:443");
  CHECK(urlOrigin("https://graph.mapillary.com@evil.example/images") == "https://evil.example");
  CHECK(urlOrigin("no scheme") == "");
}

TEST_CASE("db fetch-mapillary shares fetch-gsv's walk: a store along the route, the token nowhere") {
  EnvVar tok("SAFEDRIVE_MAPILLARY_TOKEN", kToken);
  FakeMapillary fake;
  int thumbs_500 = 0;
  fake.inject = [&](const HttpTestRequest& q) -> std::optional<HttpTestReply> {
    if (q.path.rfind("/thumb/", 0) == 0 && thumbs_500 > 0) return jsonReply({{"error", "cdn"}}, 500);
    return std::nullopt;
  };
  HttpTestServer server([&](const HttpTestRequest& q) { return fake(q); });
  fake.base = server.base();
  const fs::path dir = tempDir("fetch_mly");
  const fs::path route = writeGpxRoute(dir, 20, 60, 10);
  auto run = [&](const fs::path& out) {
    return runSafedrive(
        shellJoin({"db", "fetch-mapillary", "--route", route.string(), "--out", out.string(), "--every-m",
                   "10", "--base-url", server.base(), "--set", "mapillary.backoff_s=0.01", "--set",
                   "mapillary.backoff_max_s=0.02", "--set", "mapillary.search_radius_m=8"}));
  };
  RunResult r = run(dir / "m.sqlite");
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK(r.output.find("5 route points: 10 views stored") != std::string::npos);
  CHECK(r.output.find("db fetch-mapillary: 5/5") != std::string::npos);  // progress (stderr is no terminal)
  {
    ImageryStore s((dir / "m.sqlite").string());
    CHECK(s.count() == 10);
    CHECK(s.check().problems.empty());
  }
  thumbs_500 = 1;
  r = run(dir / "none.sqlite");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("nothing could be fetched") != std::string::npos);
  checkNoSecret(r.output, "output", kToken);
  checkNoSecretInFiles(dir, kToken);
}

TEST_CASE("config: the streetview and mapillary sections, an unknown key in them an error") {
  const SafeDriveConfig def = loadConfig("");
  CHECK(def.streetview.base_url == "https://maps.googleapis.com/maps/api/streetview");
  CHECK(def.streetview.key_env == "SAFEDRIVE_GSV_KEY");
  CHECK(def.mapillary.token_env == "SAFEDRIVE_MAPILLARY_TOKEN");
  CHECK(projectConfig("paper").streetview.max_side_px == 640);  // a config without the sections: defaults
  CHECK(errorOf([] { loadConfig("", {"streetview.api_key=abc"}); }).find("api_key") != std::string::npos);
  CHECK(errorOf([] { loadConfig("", {"mapillary.token=abc"}); }).find("token") != std::string::npos);
  const fs::path dir = tempDir("prov_cfg");
  std::ofstream(dir / "c.yaml") << "%YAML:1.0\nstreetview:\n  radius_m: 30.0\n  key: \"AIzaInAFile\"\n";
  const std::string e = errorOf([&] { loadConfig((dir / "c.yaml").string()); });
  CHECK(e.find("key") != std::string::npos);
  CHECK(e.find("c.yaml") != std::string::npos);
  CHECK(errorOf([] { loadConfig("", {"streetview.max_side_px=2048"}); }).find("640") != std::string::npos);
  CHECK(loadConfig("", {"mapillary.search_radius_m=8"}).mapillary.search_radius_m == 8);
}
