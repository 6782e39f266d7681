// The imagery store (issue 9): every field round trip, the R*Tree against a brute-force scan, derived data
// keyed by parameters, migration from schema version 1, errors that name the file, and views served from
// perspective frames and panoramas.
#include <doctest/doctest.h>
#include <sqlite3.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/geodesy.h"
#include "io/folder_view_source.h"
#include "io/imagery_store.h"
#include "io/store_view_source.h"
#include "sim/panorama.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

std::string jpegOf(const cv::Mat& img, int q = 92) {
  std::vector<unsigned char> b;
  REQUIRE(cv::imencode(".jpg", img, b, {cv::IMWRITE_JPEG_QUALITY, q}));
  return std::string(b.begin(), b.end());
}

// A textured test picture (a gradient with a few rectangles that depend on `seed`).
cv::Mat picture(int w, int h, int seed) {
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      img.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>((x * 255) / w), static_cast<uchar>((y * 255) / h),
                    static_cast<uchar>((seed * 37) % 256));
  std::mt19937 rng(static_cast<unsigned>(seed));
  for (int k = 0; k < 12; ++k) {
    const int x = static_cast<int>(rng() % static_cast<unsigned>(w)),
              y = static_cast<int>(rng() % static_cast<unsigned>(h));
    cv::rectangle(img, {x, y, w / 8, h / 8}, cv::Scalar(rng() % 256, rng() % 256, rng() % 256), cv::FILLED);
  }
  return img;
}

StoredView sample(int i) {
  StoredView v;
  v.lat_deg = 44.97 + 0.0001 * i;
  v.lon_deg = -93.27 - 0.00007 * i;
  v.alt_m = 250.5 + i;
  v.heading_deg = 10.25 + i;
  v.pitch_deg = -1.5;
  v.roll_deg = 0.75;
  v.camera_height_m = 1.42;
  v.fov_deg = 75.5;
  v.fx = 400.5;
  v.fy = 401.25;
  v.cx = 159.5;
  v.cy = 119.75;
  v.width = 320;
  v.height = 240;
  v.captured_at_ms = 1700000000123LL + i;
  v.source = "drive:test.mp4";
  v.source_key = "frame " + std::to_string(i);
  v.licence = "CC-BY-SA 4.0 test";
  v.jpeg = jpegOf(picture(320, 240, i));
  return v;
}

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void rawExec(sqlite3* db, const std::string& sql) {
  char* msg = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &msg);
  const std::string m = msg ? msg : "";
  sqlite3_free(msg);
  REQUIRE_MESSAGE(rc == SQLITE_OK, m);
}

using test::errorOf;

}  // namespace

TEST_CASE("store: every field of a view round-trips, and (source, key) is stored once") {
  const fs::path dir = test::tempDir("store-rt");
  const std::string path = (dir / "s.sqlite").string();
  std::int64_t id = 0;
  {
    ImageryStore s(path, ImageryStore::Mode::kCreate);
    id = s.insert(sample(3));
    CHECK(id > 0);
    CHECK(s.insert(sample(3)) == 0);  // the same (source, source_key): ignored
    StoredView pano = sample(4);
    pano.panorama = true;
    pano.width = 512;
    pano.height = 256;
    pano.jpeg = jpegOf(picture(512, 256, 4));
    CHECK(s.insert(pano) > 0);
  }
  const ImageryStore s(path);
  CHECK(s.schemaVersion() == ImageryStore::kSchemaVersion);
  CHECK(s.count() == 2);
  const auto v = s.get(id);
  REQUIRE(v);
  const StoredView e = sample(3);
  CHECK(v->lat_deg == e.lat_deg);
  CHECK(v->lon_deg == e.lon_deg);
  CHECK(v->alt_m == e.alt_m);
  CHECK(v->heading_deg == e.heading_deg);
  CHECK(v->pitch_deg == e.pitch_deg);
  CHECK(v->roll_deg == e.roll_deg);
  CHECK(v->camera_height_m == e.camera_height_m);
  CHECK(v->camera_height_m != v->alt_m);
  CHECK(v->fov_deg == e.fov_deg);
  CHECK(v->fx == e.fx);
  CHECK(v->fy == e.fy);
  CHECK(v->cx == e.cx);
  CHECK(v->cy == e.cy);
  CHECK(v->width == e.width);
  CHECK(v->height == e.height);
  CHECK(!v->panorama);
  CHECK(v->captured_at_ms == e.captured_at_ms);
  CHECK(v->source == e.source);
  CHECK(v->source_key == e.source_key);
  CHECK(v->licence == e.licence);
  CHECK(v->jpeg == e.jpeg);
  CHECK(s.get(id, false)->jpeg.empty());
  const StoreInfo info = s.info();
  CHECK(info.images == 2);
  CHECK(info.panoramas == 1);
  CHECK(s.check().problems.empty());
  // The journal is WAL.
  sqlite3_stmt* q = nullptr;
  REQUIRE(sqlite3_prepare_v2(s.handle(), "PRAGMA journal_mode", -1, &q, nullptr) == SQLITE_OK);
  REQUIRE(sqlite3_step(q) == SQLITE_ROW);
  CHECK(std::string(reinterpret_cast<const char*>(sqlite3_column_text(q, 0))) == "wal");
  sqlite3_finalize(q);
  // The reader over raw bytes (the fuzz entry) reads the same store from its file's bytes.
  const auto mem = ImageryStore::fromBytes(readAll(path), "copy");
  CHECK(mem->count() == 2);
  CHECK(mem->get(id)->jpeg == e.jpeg);
  fs::remove_all(dir);
}

TEST_CASE("store: R*Tree box and radius queries match a brute-force scan") {
  const fs::path dir = test::tempDir("store-rtree");
  const std::string path = (dir / "s.sqlite").string();
  ImageryStore s(path, ImageryStore::Mode::kCreate);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> dlat(44.96, 44.98), dlon(-93.29, -93.26), dh(0, 360);
  const std::string tiny = jpegOf(picture(16, 16, 1));
  std::vector<StoredView> ref;
  {
    ImageryStore::Batch b(s, 500);
    for (int i = 0; i < 3000; ++i) {
      StoredView v;
      v.lat_deg = dlat(rng);
      v.lon_deg = dlon(rng);
      v.heading_deg = dh(rng);
      v.width = v.height = 16;
      v.panorama = i % 10 == 0;
      v.source = "rand";
      v.source_key = std::to_string(i);
      v.jpeg = tiny;
      CHECK(b.add(v));
      v.id = i + 1;
      ref.push_back(v);
    }
  }
  REQUIRE(s.count() == 3000);
  for (int t = 0; t < 40; ++t) {
    const double lat = dlat(rng), lon = dlon(rng), heading = dh(rng);
    const double radius = 20.0 + t * 15.0, window = t % 2 ? 45.0 : 180.0;
    std::vector<std::int64_t> want;
    for (const auto& v : ref) {
      if (distanceM(lat, lon, v.lat_deg, v.lon_deg) > radius) continue;
      if (!v.panorama && window < 180 && std::abs(angleDiffDeg(v.heading_deg, heading)) > window) continue;
      want.push_back(v.id);
    }
    std::vector<std::int64_t> got;
    double last = -1;
    for (const auto& v : s.near(lat, lon, radius, heading, window)) {
      got.push_back(v.id);
      const double d = distanceM(lat, lon, v.lat_deg, v.lon_deg);
      CHECK(d >= last);  // nearest first
      last = d;
    }
    std::sort(got.begin(), got.end());
    CHECK(got == want);
    // A box.
    const double a0 = lat - 0.001, a1 = lat + 0.002, o0 = lon - 0.003, o1 = lon + 0.001;
    std::vector<std::int64_t> wb, gb;
    for (const auto& v : ref)
      if (v.lat_deg >= a0 && v.lat_deg <= a1 && v.lon_deg >= o0 && v.lon_deg <= o1) wb.push_back(v.id);
    for (const auto& v : s.inBox(a0, a1, o0, o1)) gb.push_back(v.id);
    CHECK(gb == wb);
  }
  fs::remove_all(dir);
}

TEST_CASE("store: derived data is keyed by the parameters that made it") {
  const fs::path dir = test::tempDir("store-derived");
  ImageryStore s((dir / "s.sqlite").string(), ImageryStore::Mode::kCreate);
  const std::int64_t id = s.insert(sample(1));
  const std::vector<cv::Point2f> pts = {{1.5f, 2.5f}, {100.25f, 50.75f}, {3, 4}};
  cv::Mat desc(3, 32, CV_8U);
  cv::randu(desc, 0, 255);
  const std::string blob = encodeFeatures(pts, desc);
  s.putDerived(id, "orb", "nfeatures=1000;scale=1.2", blob);
  CHECK(s.derived(id, "orb", "nfeatures=1000;scale=1.2") == blob);
  // Another configuration misses (its data is made again) ...
  CHECK_FALSE(s.derived(id, "orb", "nfeatures=2000;scale=1.2"));
  CHECK_FALSE(s.derived(id, "lane_mask", "nfeatures=1000;scale=1.2"));
  // ... and storing it drops the stale entry.
  s.putDerived(id, "orb", "nfeatures=2000;scale=1.2", blob + "x");
  CHECK_FALSE(s.derived(id, "orb", "nfeatures=1000;scale=1.2"));
  CHECK(s.info().derived == 1);
  std::vector<cv::Point2f> p2;
  cv::Mat d2;
  std::string why;
  REQUIRE(decodeFeatures(blob, &p2, &d2, &why));
  CHECK(p2 == pts);
  CHECK(cv::norm(d2, desc, cv::NORM_INF) == 0);
  // Malformed blobs are refused, never read past their end.
  CHECK_FALSE(decodeFeatures(blob.substr(0, blob.size() - 1), &p2, &d2, &why));
  CHECK_FALSE(decodeFeatures("SDF1\xff\xff\xff\x7f", &p2, &d2, &why));
  CHECK_FALSE(decodeFeatures("", &p2, &d2, &why));
  fs::remove_all(dir);
}

TEST_CASE("store: a schema version 1 store made by hand is migrated and keeps its views") {
  const fs::path dir = test::tempDir("store-migrate");
  const std::string path = (dir / "old.sqlite").string();
  const std::string jpeg = jpegOf(picture(64, 48, 5));
  {
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open(path.c_str(), &db) == SQLITE_OK);
    // The version 1 layout, written here independently of the store's code.
    rawExec(db, R"sql(
      CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
      CREATE TABLE images(id INTEGER PRIMARY KEY, lat REAL NOT NULL, lon REAL NOT NULL, alt REAL NOT NULL DEFAULT 0,
        heading REAL NOT NULL, pitch REAL NOT NULL DEFAULT 0, roll REAL NOT NULL DEFAULT 0,
        fov_deg REAL NOT NULL DEFAULT 0, width INTEGER NOT NULL, height INTEGER NOT NULL,
        is_panorama INTEGER NOT NULL DEFAULT 0, captured_at_ms INTEGER NOT NULL DEFAULT 0,
        source TEXT NOT NULL, source_key TEXT NOT NULL, jpeg BLOB NOT NULL, UNIQUE(source, source_key));
      CREATE VIRTUAL TABLE images_rtree USING rtree(id, min_lat, max_lat, min_lon, max_lon);
      CREATE TRIGGER images_ai AFTER INSERT ON images BEGIN
        INSERT INTO images_rtree VALUES (new.id, new.lat, new.lat, new.lon, new.lon); END;
      PRAGMA application_id=1396987460; PRAGMA user_version=1;)sql");
    sqlite3_stmt* q = nullptr;
    REQUIRE(
        sqlite3_prepare_v2(db,
                           "INSERT INTO images(lat,lon,heading,fov_deg,width,height,source,source_key,jpeg) "
                           "VALUES(44.9,-93.2,90,60,64,48,'old','a',?)",
                           -1, &q, nullptr) == SQLITE_OK);
    sqlite3_bind_blob(q, 1, jpeg.data(), static_cast<int>(jpeg.size()), SQLITE_TRANSIENT);
    REQUIRE(sqlite3_step(q) == SQLITE_DONE);
    sqlite3_finalize(q);
    sqlite3_close(db);
  }
  const ImageryStore s(path);  // read-only open migrates through a writable connection
  CHECK(s.schemaVersion() == 2);
  REQUIRE(s.count() == 1);
  const auto v = s.get(s.firstId());
  REQUIRE(v);
  CHECK(v->heading_deg == 90);
  CHECK(v->camera_height_m == 0);  // unknown in version 1
  CHECK(v->licence.empty());
  CHECK(v->jpeg == jpeg);
  CHECK(s.check().problems.empty());
  ImageryStore w(path, ImageryStore::Mode::kReadWrite);
  w.putDerived(v->id, "lane_mask", "k", "data");  // the version 2 table exists
  CHECK(w.derived(v->id, "lane_mask", "k") == std::string("data"));
  fs::remove_all(dir);
}

TEST_CASE("store: errors name the file and what is wrong") {
  const fs::path dir = test::tempDir("store-errors");
  const std::string text = (dir / "notes.sqlite").string();
  std::ofstream(text) << "this is not a database, just some text that is long enough to be a header\n";
  std::string e = errorOf([&] { ImageryStore s(text); });
  CHECK(e.find(text) != std::string::npos);
  CHECK(e.find("not a SafeDrive imagery store") != std::string::npos);

  const std::string other = (dir / "other.sqlite").string();
  {
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open(other.c_str(), &db) == SQLITE_OK);
    rawExec(db, "CREATE TABLE t(x); INSERT INTO t VALUES(1);");
    sqlite3_close(db);
  }
  e = errorOf([&] { ImageryStore s(other); });
  CHECK(e.find(other) != std::string::npos);
  CHECK(e.find("not a SafeDrive imagery store") != std::string::npos);

  const std::string newer = (dir / "newer.sqlite").string();
  {
    ImageryStore s(newer, ImageryStore::Mode::kCreate);
    rawExec(s.handle(), "PRAGMA user_version=9");
  }
  e = errorOf([&] { ImageryStore s(newer); });
  CHECK(e.find(newer) != std::string::npos);
  CHECK(e.find("schema version 9 is newer") != std::string::npos);

  e = errorOf([&] { ImageryStore s((dir / "missing.sqlite").string()); });
  CHECK(e.find("missing.sqlite: imagery store does not exist") != std::string::npos);

  // A store whose pages were overwritten is reported corrupt (or as no store), never read as a good one.
  const std::string bad = (dir / "bad.sqlite").string();
  {
    ImageryStore s(bad, ImageryStore::Mode::kCreate);
    for (int i = 0; i < 20; ++i) s.insert(sample(i));
    rawExec(s.handle(), "PRAGMA wal_checkpoint(TRUNCATE)");
  }
  {
    std::fstream f(bad, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096);  // page 2 onwards: the schema's tables
    const std::string junk(8192, '\x5a');
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  e = errorOf([&] {
    ImageryStore s(bad);
    const StoreCheck c = s.check();
    if (!c.problems.empty()) throw std::runtime_error(bad + ": corrupt: " + c.problems.front());
    s.all();
  });
  MESSAGE("damaged store: " << e);
  CHECK(e.find(bad) != std::string::npos);
  CHECK((e.find("corrupt") != std::string::npos || e.find("malformed") != std::string::npos));

  // The reader over raw bytes (the fuzz entry) refuses the same inputs the same way.
  CHECK(errorOf([&] { ImageryStore::fromBytes(readAll(text), "bytes"); }).find("bytes") != std::string::npos);
  CHECK(errorOf([&] { ImageryStore::fromBytes("", "empty"); }).find("empty") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("store: blob decoding refuses what is no JPEG, cut short or claims too many pixels") {
  const std::string good = jpegOf(picture(64, 48, 2));
  int w = 0, h = 0;
  REQUIRE(jpegSize(reinterpret_cast<const std::uint8_t*>(good.data()), good.size(), &w, &h));
  CHECK(w == 64);
  CHECK(h == 48);
  std::string why;
  CHECK(decodeViewBlob(good, 1 << 20, &why).size() == cv::Size(64, 48));
  CHECK(decodeViewBlob(good.substr(0, good.size() / 2), 1 << 20, &why).empty());
  CHECK(why.find("truncated") != std::string::npos);
  CHECK(decodeViewBlob("hello", 1 << 20, &why).empty());
  CHECK(decodeViewBlob(good, 1000, &why).empty());
  CHECK(why.find("64x48") != std::string::npos);
  // A header claiming 20000 x 20000 is refused before decoding.
  std::string huge = good;
  for (std::size_t i = 2; i + 8 < huge.size(); ++i)
    if (static_cast<unsigned char>(huge[i]) == 0xFF && static_cast<unsigned char>(huge[i + 1]) == 0xC0) {
      huge[i + 5] = static_cast<char>(20000 >> 8);
      huge[i + 6] = static_cast<char>(20000 & 0xff);
      huge[i + 7] = static_cast<char>(20000 >> 8);
      huge[i + 8] = static_cast<char>(20000 & 0xff);
      break;
    }
  CHECK(decodeViewBlob(huge, std::int64_t{64} << 20, &why).empty());
  CHECK(why.find("20000x20000") != std::string::npos);
  // Every prefix of a JPEG is safe to read.
  for (std::size_t n = 0; n < good.size(); n += 7) {
    jpegSize(reinterpret_cast<const std::uint8_t*>(good.data()), n, &w, &h);
    decodeViewBlob(good.substr(0, n), 1 << 20, &why);
  }
}

TEST_CASE("store view source: the folder's views exactly, and panoramas rendered at any angle") {
  const fs::path dir = test::tempDir("store-views");
  const fs::path folder = dir / "db";
  fs::create_directories(folder);
  // A folder database: 10 frames 3 m apart heading east, and the same in a store.
  std::string csv = "file,lat,lon,heading,pitch,fov,alt,roll,camera_height_m\n";
  const LocalEnu enu(44.97, -93.27);
  const std::string store_path = (dir / "s.sqlite").string();
  {
    ImageryStore s(store_path, ImageryStore::Mode::kCreate);
    for (int i = 0; i < 10; ++i) {
      const LatLon ll = enu.toGeo(Eigen::Vector3d(3.0 * i, 0, 0));
      const std::string name = "f" + std::to_string(i) + ".jpg";
      const std::string bytes = jpegOf(picture(320, 240, 10 + i));
      std::ofstream(folder / name, std::ios::binary) << bytes;
      char row[256];
      std::snprintf(row, sizeof row, "%s,%.9f,%.9f,%.3f,%.3f,70,250,0.5,1.4\n", name.c_str(), ll.lat_deg,
                    ll.lon_deg, 90.0 + i, -1.0);
      csv += row;
      StoredView v;
      char lat_s[32], lon_s[32];
      std::snprintf(lat_s, sizeof lat_s, "%.9f", ll.lat_deg);
      std::snprintf(lon_s, sizeof lon_s, "%.9f", ll.lon_deg);
      v.lat_deg = std::stod(lat_s);
      v.lon_deg = std::stod(lon_s);
      v.heading_deg = 90.0 + i;
      v.pitch_deg = -1.0;
      v.roll_deg = 0.5;
      v.alt_m = 250;
      v.fov_deg = 70;
      v.camera_height_m = 1.4;
      v.width = 320;
      v.height = 240;
      v.source = "folder";
      v.source_key = name;
      v.jpeg = bytes;
      s.insert(v);
    }
  }
  std::ofstream(folder / "poses.csv") << csv;
  FolderSourceOptions opt;
  opt.max_distance_m = 10;
  const FolderViewSource fsrc(folder.string(), opt);
  const auto ssrc = openViewSource(store_path, opt);
  CHECK(dynamic_cast<StoreViewSource*>(ssrc.get()) != nullptr);
  CHECK(dynamic_cast<FolderViewSource*>(openViewSource(folder.string(), opt).get()) != nullptr);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> x(-5, 35), y(-4, 4), dh(-70, 70), dp(-5, 5);
  int served = 0;
  for (int t = 0; t < 60; ++t) {
    ViewRequest r;
    const LatLon ll = enu.toGeo(Eigen::Vector3d(x(rng), y(rng), 0));
    r.lat_deg = ll.lat_deg;
    r.lon_deg = ll.lon_deg;
    r.heading_deg = 95 + dh(rng);
    r.pitch_deg = dp(rng);
    r.fov_deg = 60;
    r.width = 200;
    r.height = 150;
    const ViewResult a = fsrc.fetch(r), b = ssrc->fetch(r);
    REQUIRE(a.view.has_value() == b.view.has_value());
    if (!a.view) continue;
    ++served;
    CHECK(fs::path(a.view->source).filename().string() ==
          ImageryStore(store_path)
              .get(std::stoll(b.view->source.substr(b.view->source.find('#') + 1)))
              ->source_key);
    CHECK(cv::norm(a.view->image, b.view->image, cv::NORM_INF) == 0);
    CHECK(a.view->pose.heading_deg == b.view->pose.heading_deg);
    CHECK(b.view->camera_height_m == 1.4);
  }
  CHECK(served > 20);

  // Panoramas: rendered at the requested angle, equal to the simulator's projection of the same pixels.
  const cv::Mat pano = picture(1024, 512, 99);
  const std::string pano_jpeg = jpegOf(pano, 95);
  std::string why;
  const cv::Mat pano_decoded = decodeViewBlob(pano_jpeg, 1 << 24, &why);
  {
    ImageryStore s(store_path, ImageryStore::Mode::kReadWrite);
    StoredView p;
    const LatLon ll = enu.toGeo(Eigen::Vector3d(100, 0, 0));
    p.lat_deg = ll.lat_deg;
    p.lon_deg = ll.lon_deg;
    p.heading_deg = 30;
    p.panorama = true;
    p.width = 1024;
    p.height = 512;
    p.source = "pano";
    p.source_key = "pano_0";
    p.jpeg = pano_jpeg;
    REQUIRE(s.insert(p) > 0);
  }
  const StoreViewSource src2(store_path, opt);
  ViewRequest r;
  const LatLon ll = enu.toGeo(Eigen::Vector3d(101, 1, 0));
  r.lat_deg = ll.lat_deg;
  r.lon_deg = ll.lon_deg;
  r.fov_deg = 80;
  r.width = 160;
  r.height = 120;
  std::string k0;
  for (double h : {0.0, 120.0, 250.0}) {
    r.heading_deg = h;
    r.pitch_deg = h / 50;
    const ViewResult v = src2.fetch(r);
    REQUIRE_MESSAGE(v.view, v.reason);
    CHECK(v.view->pose.heading_deg == doctest::Approx(h));
    CHECK(v.view->key != k0);
    k0 = v.view->key;
    const cv::Mat want = sim::perspectiveFromPanorama(pano_decoded, 30, h, h / 50, 80, 160, 120);
    CHECK(cv::norm(v.view->image, want, cv::NORM_INF) == 0);
  }
  const auto nearby = src2.near(ll.lat_deg, ll.lon_deg, 5, 0, 10);
  REQUIRE(nearby.size() == 1);
  CHECK(nearby[0].panorama);
  fs::remove_all(dir);
}
