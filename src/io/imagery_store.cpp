#include "io/imagery_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

#include "core/geodesy.h"

namespace sd {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------------------
// Blob readers (no SQLite): every one is safe on arbitrary bytes.

bool jpegSize(const std::uint8_t* d, std::size_t n, int* width, int* height) {
  if (!d || n < 4 || d[0] != 0xFF || d[1] != 0xD8) return false;
  std::size_t i = 2;
  while (i + 1 < n) {
    if (d[i] != 0xFF) return false;     // segments follow each other back to back until SOS
    while (i < n && d[i] == 0xFF) ++i;  // fill bytes
    if (i >= n) return false;
    const std::uint8_t m = d[i++];
    if (m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) continue;  // no length
    if (m == 0xD9 || m == 0xDA) return false;                          // EOI / SOS before any SOF
    if (i + 2 > n) return false;
    const std::size_t len = (static_cast<std::size_t>(d[i]) << 8) | d[i + 1];
    if (len < 2 || i + len > n) return false;
    const bool sof = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
    if (sof) {
      if (len < 7) return false;
      const int h = (d[i + 3] << 8) | d[i + 4];
      const int w = (d[i + 5] << 8) | d[i + 6];
      if (w <= 0 || h <= 0) return false;
      *width = w;
      *height = h;
      return true;
    }
    i += len;
  }
  return false;
}

cv::Mat decodeViewBlob(const std::string& bytes, std::int64_t max_pixels, std::string* why) {
  auto no = [&](const std::string& w) {
    if (why) *why = w;
    return cv::Mat();
  };
  const auto* d = reinterpret_cast<const std::uint8_t*>(bytes.data());
  int w = 0, h = 0;
  if (!jpegSize(d, bytes.size(), &w, &h)) return no("not a JPEG (or its header is cut short)");
  if (static_cast<std::int64_t>(w) * h > max_pixels)
    return no("JPEG header claims " + std::to_string(w) + "x" + std::to_string(h) + ", above the limit of " +
              std::to_string(max_pixels) + " pixels");
  // A JPEG ends with EOI (FF D9); some writers append metadata after it (looked for in the last 4 KiB, as
  // loadImage does). libjpeg only warns about a cut-off file and OpenCV returns a half-grey picture.
  bool eoi = false;
  for (std::size_t k = bytes.size() > 4096 ? bytes.size() - 4096 : 2; k + 1 < bytes.size() && !eoi; ++k)
    eoi = d[k] == 0xFF && d[k + 1] == 0xD9;
  if (!eoi) return no("JPEG is truncated (no end-of-image marker)");
  cv::Mat img;
  try {
    img = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<std::uint8_t*>(d)),
                       cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return no(std::string("JPEG does not decode: ") + e.what());
  }
  if (img.empty()) return no("JPEG does not decode");
  if (img.cols != w || img.rows != h) return no("JPEG decodes to another size than its header says");
  return img;
}

namespace {

template <class T>
void putPod(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <class T>
bool getPod(const std::string& in, std::size_t& at, T* v) {
  if (at + sizeof(T) > in.size()) return false;
  std::memcpy(v, in.data() + at, sizeof(T));
  at += sizeof(T);
  return true;
}

}  // namespace

std::string encodeFeatures(const std::vector<cv::Point2f>& points, const cv::Mat& descriptors) {
  std::string out = "SDF1";
  putPod<std::uint32_t>(out, static_cast<std::uint32_t>(points.size()));
  for (const auto& p : points) {
    putPod<float>(out, p.x);
    putPod<float>(out, p.y);
  }
  const cv::Mat d = descriptors.isContinuous() ? descriptors : descriptors.clone();
  putPod<std::int32_t>(out, d.empty() ? CV_8U : d.type());
  putPod<std::int32_t>(out, d.rows);
  putPod<std::int32_t>(out, d.cols);
  if (!d.empty()) out.append(reinterpret_cast<const char*>(d.data), d.total() * d.elemSize());
  return out;
}

bool decodeFeatures(const std::string& in, std::vector<cv::Point2f>* points, cv::Mat* descriptors,
                    std::string* why) {
  auto no = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (in.size() < 4 || in.compare(0, 4, "SDF1") != 0) return no("not a feature blob (no SDF1 tag)");
  std::size_t at = 4;
  std::uint32_t n = 0;
  if (!getPod(in, at, &n)) return no("feature blob cut short (count)");
  if (n > (in.size() - at) / 8) return no("feature blob claims more points than it holds");
  std::vector<cv::Point2f> pts(n);
  for (auto& p : pts) {
    getPod(in, at, &p.x);
    getPod(in, at, &p.y);
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) return no("feature blob has a non-finite point");
  }
  std::int32_t type = 0, rows = 0, cols = 0;
  if (!getPod(in, at, &type) || !getPod(in, at, &rows) || !getPod(in, at, &cols))
    return no("feature blob cut short (descriptor header)");
  if (type != CV_8U && type != CV_32F) return no("feature blob has an unknown descriptor type");
  if (rows < 0 || cols < 0 || cols > 4096) return no("feature blob has a bad descriptor size");
  if (rows != 0 && static_cast<std::uint32_t>(rows) != n) return no("feature blob: descriptors != points");
  const std::size_t elem = type == CV_8U ? 1 : 4;
  const std::size_t bytes = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols) * elem;
  if (bytes != in.size() - at) return no("feature blob: descriptor bytes do not match their size");
  cv::Mat d;
  if (rows > 0 && cols > 0) {
    d.create(rows, cols, type);
    std::memcpy(d.data, in.data() + at, bytes);
  }
  if (points) *points = std::move(pts);
  if (descriptors) *descriptors = d;
  return true;
}

// ---------------------------------------------------------------------------------------------------------
// SQLite helpers.

namespace {

const char* kColumns =
    "i.id,i.lat,i.lon,i.alt,i.heading,i.pitch,i.roll,i.camera_height_m,i.fov_deg,i.fx,i.fy,i.cx,i.cy,"
    "i.width,i.height,i.is_panorama,i.captured_at_ms,i.source,i.source_key,i.licence";

// Schema version 1 (the first stores): views without camera height, intrinsics or licence, no derived data.
const char* kSchemaV1 = R"sql(
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE images(
  id INTEGER PRIMARY KEY,
  lat REAL NOT NULL, lon REAL NOT NULL, alt REAL NOT NULL DEFAULT 0,
  heading REAL NOT NULL, pitch REAL NOT NULL DEFAULT 0, roll REAL NOT NULL DEFAULT 0,
  fov_deg REAL NOT NULL DEFAULT 0,
  width INTEGER NOT NULL, height INTEGER NOT NULL,
  is_panorama INTEGER NOT NULL DEFAULT 0,
  captured_at_ms INTEGER NOT NULL DEFAULT 0,
  source TEXT NOT NULL, source_key TEXT NOT NULL,
  jpeg BLOB NOT NULL,
  UNIQUE(source, source_key));
CREATE VIRTUAL TABLE images_rtree USING rtree(id, min_lat, max_lat, min_lon, max_lon);
CREATE TRIGGER images_ai AFTER INSERT ON images BEGIN
  INSERT INTO images_rtree VALUES (new.id, new.lat, new.lat, new.lon, new.lon); END;
CREATE TRIGGER images_ad AFTER DELETE ON images BEGIN
  DELETE FROM images_rtree WHERE id = old.id; END;
CREATE TRIGGER images_au AFTER UPDATE OF lat, lon ON images BEGIN
  UPDATE images_rtree SET min_lat = new.lat, max_lat = new.lat, min_lon = new.lon, max_lon = new.lon
  WHERE id = new.id; END;
)sql";

// Version 1 -> 2: the camera's height above the road, intrinsics, licence; derived data keyed by parameters.
const char* kMigrateV1toV2 = R"sql(
ALTER TABLE images ADD COLUMN camera_height_m REAL NOT NULL DEFAULT 0;
ALTER TABLE images ADD COLUMN fx REAL NOT NULL DEFAULT 0;
ALTER TABLE images ADD COLUMN fy REAL NOT NULL DEFAULT 0;
ALTER TABLE images ADD COLUMN cx REAL NOT NULL DEFAULT 0;
ALTER TABLE images ADD COLUMN cy REAL NOT NULL DEFAULT 0;
ALTER TABLE images ADD COLUMN licence TEXT NOT NULL DEFAULT '';
CREATE TABLE derived(
  image_id INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
  kind TEXT NOT NULL, params_key TEXT NOT NULL, data BLOB NOT NULL,
  PRIMARY KEY(image_id, kind, params_key));
CREATE TABLE image_data(id INTEGER PRIMARY KEY REFERENCES images(id) ON DELETE CASCADE, jpeg BLOB NOT NULL);
INSERT INTO image_data(id, jpeg) SELECT id, jpeg FROM images;
ALTER TABLE images DROP COLUMN jpeg;
)sql";
// (Version 2 keeps the JPEG bytes in their own table: a row of `images` is then ~150 bytes, so a position
// query reads a few pages instead of a page per view.)

class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& sql, const std::function<void(const std::string&)>& fail)
      : fail_(fail) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s_, nullptr) != SQLITE_OK) fail_("cannot prepare a query");
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  void bind(int i, double v) { sqlite3_bind_double(s_, i, v); }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(s_, i, v); }
  void bind(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void bindBlob(int i, const std::string& v) {
    sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail_("query failed");
    return false;
  }
  double d(int c) const { return sqlite3_column_double(s_, c); }
  std::int64_t i(int c) const { return sqlite3_column_int64(s_, c); }
  std::string t(int c) const {
    const auto* p = sqlite3_column_blob(s_, c);
    const int n = sqlite3_column_bytes(s_, c);
    return p ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
  }
  sqlite3_stmt* get() { return s_; }

 private:
  sqlite3_stmt* s_ = nullptr;
  std::function<void(const std::string&)> fail_;
};

StoredView rowToView(Stmt& q, bool with_jpeg) {
  StoredView v;
  v.id = q.i(0);
  v.lat_deg = q.d(1);
  v.lon_deg = q.d(2);
  v.alt_m = q.d(3);
  v.heading_deg = q.d(4);
  v.pitch_deg = q.d(5);
  v.roll_deg = q.d(6);
  v.camera_height_m = q.d(7);
  v.fov_deg = q.d(8);
  v.fx = q.d(9);
  v.fy = q.d(10);
  v.cx = q.d(11);
  v.cy = q.d(12);
  v.width = static_cast<int>(q.i(13));
  v.height = static_cast<int>(q.i(14));
  v.panorama = q.i(15) != 0;
  v.captured_at_ms = q.i(16);
  v.source = q.t(17);
  v.source_key = q.t(18);
  v.licence = q.t(19);
  if (with_jpeg) v.jpeg = q.t(20);
  return v;
}

std::string hex32(std::int64_t v) {
  char b[32];
  std::snprintf(b, sizeof b, "0x%08llx", static_cast<unsigned long long>(v & 0xffffffffLL));
  return b;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------

std::string ImageryStore::err() const { return db_ ? sqlite3_errmsg(db_) : "cannot open"; }

void ImageryStore::fail(const std::string& what) const {
  const int code = db_ ? (sqlite3_extended_errcode(db_) & 0xff) : SQLITE_CANTOPEN;
  if (code == SQLITE_CORRUPT) throw std::runtime_error(path_ + ": corrupt: " + what + ": " + err());
  if (code == SQLITE_NOTADB)
    throw std::runtime_error(path_ + ": not a SafeDrive imagery store (not an SQLite file: " + err() + ")");
  throw std::runtime_error(path_ + ": " + what + ": " + err());
}

void ImageryStore::exec(const std::string& sql) const {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &msg) != SQLITE_OK) {
    const std::string m = msg ? msg : "";
    sqlite3_free(msg);
    fail(m.empty() ? "statement failed" : m);
  }
}

bool ImageryStore::looksLikeStore(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return false;
  std::ifstream in(path, std::ios::binary);
  char head[16] = {};
  in.read(head, 16);
  return in.gcount() == 16 && std::memcmp(head, "SQLite format 3\0", 16) == 0;
}

ImageryStore::ImageryStore(const std::string& path, Mode mode) : path_(path) { openPath(mode); }

void ImageryStore::openPath(Mode mode) {
  std::error_code ec;
  if (mode != Mode::kCreate && !fs::exists(path_, ec))
    throw std::runtime_error(path_ + ": imagery store does not exist");
  if (fs::is_directory(path_, ec))
    throw std::runtime_error(path_ + ": is a folder, not a SafeDrive imagery store file");
  const int flags = mode == Mode::kReadOnly    ? SQLITE_OPEN_READONLY
                    : mode == Mode::kReadWrite ? SQLITE_OPEN_READWRITE
                                               : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
  if (sqlite3_open_v2(path_.c_str(), &db_, flags | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    const std::string m = err();
    sqlite3_close(db_);
    db_ = nullptr;
    throw std::runtime_error(path_ + ": cannot open the imagery store: " + m);
  }
  sqlite3_extended_result_codes(db_, 1);
  sqlite3_busy_timeout(db_, 5000);
  try {
    setUp(mode);
  } catch (...) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

std::unique_ptr<ImageryStore> ImageryStore::fromBytes(const std::string& bytes, const std::string& name) {
  std::unique_ptr<ImageryStore> s(new ImageryStore());
  s->path_ = name;
  s->memory_ = true;
  if (sqlite3_open_v2(":memory:", &s->db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_FULLMUTEX, nullptr) !=
      SQLITE_OK)
    throw std::runtime_error(name + ": cannot open an in-memory database");
  sqlite3_extended_result_codes(s->db_, 1);
  auto* buf = static_cast<unsigned char*>(sqlite3_malloc64(bytes.size() ? bytes.size() : 1));
  if (!buf) throw std::runtime_error(name + ": out of memory");
  std::memcpy(buf, bytes.data(), bytes.size());
  // A WAL-mode file (header bytes 18/19 = 2) is read here as a rollback-journal file: no -wal beside it.
  if (bytes.size() >= 20 && buf[18] == 2 && buf[19] == 2) buf[18] = buf[19] = 1;
  if (sqlite3_deserialize(s->db_, "main", buf, static_cast<sqlite3_int64>(bytes.size()),
                          static_cast<sqlite3_int64>(bytes.size()),
                          SQLITE_DESERIALIZE_FREEONCLOSE | SQLITE_DESERIALIZE_READONLY) != SQLITE_OK)
    s->fail("cannot read the bytes as a database");
  s->setUp(Mode::kReadOnly);
  return s;
}

ImageryStore::~ImageryStore() {
  if (!db_) return;
  if (in_tx_) sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
  sqlite3_close(db_);
}

void ImageryStore::setUp(Mode mode) {
  std::int64_t app = 0, version = 0, tables = 0;
  {
    Stmt q(db_, "PRAGMA application_id", [this](const std::string& w) { fail(w); });
    if (q.step()) app = q.i(0);
  }
  {
    Stmt q(db_, "PRAGMA user_version", [this](const std::string& w) { fail(w); });
    if (q.step()) version = q.i(0);
  }
  {
    Stmt q(db_, "SELECT count(*) FROM sqlite_master", [this](const std::string& w) { fail(w); });
    if (q.step()) tables = q.i(0);
  }
  if (app == 0 && tables == 0) {
    if (mode == Mode::kReadOnly)
      throw std::runtime_error(path_ + ": empty database, not a SafeDrive imagery store");
    exec("PRAGMA journal_mode=WAL");
    createSchema();
    version = kSchemaVersion;
  } else if (app != kApplicationId) {
    throw std::runtime_error(path_ +
                             ": not a SafeDrive imagery store (an SQLite database with application_id " +
                             hex32(app) + ", a store has " + hex32(kApplicationId) + ")");
  }
  if (version > kSchemaVersion)
    throw std::runtime_error(path_ + ": schema version " + std::to_string(version) +
                             " is newer than this safedrive's (" + std::to_string(kSchemaVersion) +
                             "): use a newer safedrive");
  if (version < 1) throw std::runtime_error(path_ + ": corrupt: schema version " + std::to_string(version));
  if (version < kSchemaVersion) {
    if (mode == Mode::kReadOnly) {
      if (memory_)
        throw std::runtime_error(path_ + ": schema version " + std::to_string(version) +
                                 " needs migrating, which a read-only copy cannot");
      // Migrate through a writable connection, then go on reading.
      sqlite3_close(db_);
      db_ = nullptr;
      { ImageryStore rw(path_, Mode::kReadWrite); }
      openPath(Mode::kReadOnly);
      return;
    }
    migrate(static_cast<int>(version));
    version = kSchemaVersion;
  }
  version_ = static_cast<int>(version);
  if (mode != Mode::kReadOnly) {
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=NORMAL");  // WAL + NORMAL: a process crash never loses a committed batch
  }
  exec("PRAGMA foreign_keys=ON");
  // Reads through a memory map and a 32 MB page cache: a query touches pages, not system calls.
  exec("PRAGMA mmap_size=1073741824");
  exec("PRAGMA cache_size=-32000");
  // The tables a store has: a file that lost one is damaged, not a store of another version.
  for (const char* t : {"images", "images_rtree", "image_data", "derived", "meta"}) {
    Stmt q(db_, std::string("SELECT 1 FROM sqlite_master WHERE name='") + t + "'",
           [this](const std::string& w) { fail(w); });
    if (!q.step()) throw std::runtime_error(path_ + ": corrupt: the store has no table '" + t + "'");
  }
}

void ImageryStore::createSchema() {
  exec("BEGIN IMMEDIATE");
  exec(kSchemaV1);
  exec("PRAGMA application_id=" + std::to_string(kApplicationId));
  exec("PRAGMA user_version=1");
  const auto now =
      std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch())
          .count();
  exec("INSERT INTO meta VALUES('created_by','safedrive'),('created_at','" + std::to_string(now) + "')");
  exec("COMMIT");
  migrate(1);
}

void ImageryStore::migrate(int from) {
  exec("BEGIN IMMEDIATE");
  try {
    if (from < 2) exec(kMigrateV1toV2);
    exec("PRAGMA user_version=" + std::to_string(kSchemaVersion));
    exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

void ImageryStore::begin() {
  if (!in_tx_) {
    exec("BEGIN IMMEDIATE");
    in_tx_ = true;
  }
}

void ImageryStore::commitTx() {
  if (in_tx_) {
    in_tx_ = false;
    exec("COMMIT");
  }
}

std::int64_t ImageryStore::insertLocked(const StoredView& v) {
  if (!std::isfinite(v.lat_deg) || !std::isfinite(v.lon_deg) || std::abs(v.lat_deg) > 90 ||
      std::abs(v.lon_deg) > 180)
    throw std::runtime_error(path_ + ": view " + v.source + "/" + v.source_key + ": position out of range");
  if (v.width <= 0 || v.height <= 0 || v.jpeg.empty())
    throw std::runtime_error(path_ + ": view " + v.source + "/" + v.source_key + ": no image");
  Stmt q(db_,
         "INSERT OR IGNORE INTO images(lat,lon,alt,heading,pitch,roll,camera_height_m,fov_deg,fx,fy,cx,cy,"
         "width,height,is_panorama,captured_at_ms,source,source_key,licence) "
         "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
         [this](const std::string& w) { fail(w); });
  int k = 1;
  for (double x : {v.lat_deg, v.lon_deg, v.alt_m, v.heading_deg, v.pitch_deg, v.roll_deg, v.camera_height_m,
                   v.fov_deg, v.fx, v.fy, v.cx, v.cy})
    q.bind(k++, x);
  q.bind(k++, static_cast<std::int64_t>(v.width));
  q.bind(k++, static_cast<std::int64_t>(v.height));
  q.bind(k++, static_cast<std::int64_t>(v.panorama ? 1 : 0));
  q.bind(k++, v.captured_at_ms);
  q.bind(k++, v.source);
  q.bind(k++, v.source_key);
  q.bind(k++, v.licence);
  q.step();
  if (sqlite3_changes(db_) == 0) return 0;
  const std::int64_t id = sqlite3_last_insert_rowid(db_);
  Stmt b(db_, "INSERT INTO image_data(id, jpeg) VALUES(?, ?)", [this](const std::string& w) { fail(w); });
  b.bind(1, id);
  b.bindBlob(2, v.jpeg);
  b.step();
  return id;
}

std::int64_t ImageryStore::insert(const StoredView& v) {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  const bool outer = in_tx_;
  begin();
  const std::int64_t id = insertLocked(v);
  if (!outer) commitTx();
  return id;
}

ImageryStore::Batch::Batch(ImageryStore& store, int batch_size) : s_(store), size_(std::max(1, batch_size)) {}

ImageryStore::Batch::~Batch() {
  try {
    commit();
  } catch (...) {
  }
}

bool ImageryStore::Batch::add(const StoredView& v) {
  std::lock_guard<std::recursive_mutex> lock(s_.mu_);
  s_.begin();
  const bool added = s_.insertLocked(v) != 0;
  if (++pending_ >= size_) commit();
  return added;
}

void ImageryStore::Batch::commit() {
  std::lock_guard<std::recursive_mutex> lock(s_.mu_);
  if (pending_ == 0) return;
  s_.commitTx();
  pending_ = 0;
  ++batches_;
  if (on_commit) on_commit(batches_);
}

bool ImageryStore::contains(const std::string& source, const std::string& source_key) const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_, "SELECT 1 FROM images WHERE source=? AND source_key=?",
         [this](const std::string& w) { fail(w); });
  q.bind(1, source);
  q.bind(2, source_key);
  return q.step();
}

std::optional<StoredView> ImageryStore::get(std::int64_t id, bool with_jpeg) const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_,
         std::string("SELECT ") + kColumns + (with_jpeg ? ",d.jpeg" : "") +
             " FROM images i LEFT JOIN image_data d ON d.id = i.id WHERE i.id=?",
         [this](const std::string& w) { fail(w); });
  q.bind(1, id);
  if (!q.step()) return std::nullopt;
  return rowToView(q, with_jpeg);
}

std::vector<StoredView> ImageryStore::query(const std::string& sql, const std::vector<double>& args) const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_, sql, [this](const std::string& w) { fail(w); });
  for (std::size_t k = 0; k < args.size(); ++k) q.bind(static_cast<int>(k + 1), args[k]);
  std::vector<StoredView> out;
  while (q.step()) out.push_back(rowToView(q, false));
  return out;
}

std::vector<StoredView> ImageryStore::inBox(double min_lat, double max_lat, double min_lon,
                                            double max_lon) const {
  // The R*Tree keeps 32-bit floats rounded outwards: its answer is a superset, made exact here.
  std::vector<StoredView> v =
      query(std::string("SELECT ") + kColumns +
                " FROM images_rtree r JOIN images i ON i.id = r.id WHERE r.max_lat >= ? "
                "AND r.min_lat <= ? AND r.max_lon >= ? AND r.min_lon <= ? ORDER BY i.id",
            {min_lat, max_lat, min_lon, max_lon});
  v.erase(std::remove_if(v.begin(), v.end(),
                         [&](const StoredView& s) {
                           return s.lat_deg < min_lat || s.lat_deg > max_lat || s.lon_deg < min_lon ||
                                  s.lon_deg > max_lon;
                         }),
          v.end());
  return v;
}

std::vector<StoredView> ImageryStore::aroundBox(double lat, double lon, double radius_m) const {
  if (!std::isfinite(lat) || !std::isfinite(lon) || !(radius_m >= 0)) return {};
  // A box that holds the circle: 1 degree of latitude is at least 110.5 km, of longitude that times cos(lat).
  const double dlat = radius_m / 110000.0 + 1e-9;
  const double c = std::cos(std::min(89.9, std::abs(lat) + dlat) * M_PI / 180.0);
  const double dlon = std::min(180.0, dlat / std::max(c, 1e-6));
  return inBox(lat - dlat, lat + dlat, lon - dlon, lon + dlon);
}

std::vector<StoredView> ImageryStore::near(double lat, double lon, double radius_m, double heading_deg,
                                           double heading_window_deg) const {
  std::vector<StoredView> box = aroundBox(lat, lon, radius_m);
  std::vector<std::pair<double, StoredView>> hits;
  for (auto& s : box) {
    const double d = distanceM(lat, lon, s.lat_deg, s.lon_deg);
    if (d > radius_m) continue;
    if (!s.panorama && heading_window_deg < 180 &&
        std::abs(angleDiffDeg(s.heading_deg, heading_deg)) > heading_window_deg)
      continue;
    hits.emplace_back(d, std::move(s));
  }
  std::stable_sort(hits.begin(), hits.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<StoredView> out;
  out.reserve(hits.size());
  for (auto& h : hits) out.push_back(std::move(h.second));
  return out;
}

std::vector<StoredView> ImageryStore::all() const {
  return query(std::string("SELECT ") + kColumns + " FROM images i ORDER BY i.id", {});
}

std::int64_t ImageryStore::count() const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_, "SELECT count(*) FROM images", [this](const std::string& w) { fail(w); });
  return q.step() ? q.i(0) : 0;
}

std::int64_t ImageryStore::firstId() const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_, "SELECT min(id) FROM images", [this](const std::string& w) { fail(w); });
  return q.step() ? q.i(0) : 0;
}

std::optional<std::string> ImageryStore::derived(std::int64_t image_id, const std::string& kind,
                                                 const std::string& params_key) const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  Stmt q(db_, "SELECT data FROM derived WHERE image_id=? AND kind=? AND params_key=?",
         [this](const std::string& w) { fail(w); });
  q.bind(1, image_id);
  q.bind(2, kind);
  q.bind(3, params_key);
  if (!q.step()) return std::nullopt;
  return q.t(0);
}

void ImageryStore::putDerived(std::int64_t image_id, const std::string& kind, const std::string& params_key,
                              const std::string& data) {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  const bool outer = in_tx_;
  begin();
  {
    Stmt del(db_, "DELETE FROM derived WHERE image_id=? AND kind=? AND params_key<>?",
             [this](const std::string& w) { fail(w); });
    del.bind(1, image_id);
    del.bind(2, kind);
    del.bind(3, params_key);
    del.step();
    Stmt q(db_, "INSERT OR REPLACE INTO derived(image_id,kind,params_key,data) VALUES(?,?,?,?)",
           [this](const std::string& w) { fail(w); });
    q.bind(1, image_id);
    q.bind(2, kind);
    q.bind(3, params_key);
    q.bindBlob(4, data);
    q.step();
  }
  if (!outer) commitTx();
}

StoreInfo ImageryStore::info() const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  auto failer = [this](const std::string& w) { fail(w); };
  StoreInfo s;
  s.schema_version = version_;
  {
    Stmt q(db_,
           "SELECT count(*), coalesce(sum(is_panorama),0), min(lat), max(lat), min(lon), max(lon), "
           "(SELECT coalesce(sum(length(jpeg)),0) FROM image_data) FROM images",
           failer);
    if (q.step()) {
      s.images = q.i(0);
      s.panoramas = q.i(1);
      s.min_lat = q.d(2);
      s.max_lat = q.d(3);
      s.min_lon = q.d(4);
      s.max_lon = q.d(5);
      s.bytes = q.i(6);
    }
  }
  {
    Stmt q(db_, "SELECT count(*) FROM derived", failer);
    if (q.step()) s.derived = q.i(0);
  }
  Stmt q(db_, "SELECT source, count(*) FROM images GROUP BY source ORDER BY source", failer);
  while (q.step()) s.sources.emplace_back(q.t(0), q.i(1));
  return s;
}

StoreCheck ImageryStore::check(const std::function<void(std::int64_t, std::int64_t)>& progress) const {
  std::lock_guard<std::recursive_mutex> lock(mu_);
  StoreCheck out;
  auto failer = [this](const std::string& w) { fail(w); };
  auto rows = [&](const std::string& sql, const std::string& label) {
    try {
      Stmt q(db_, sql, failer);
      while (q.step()) {
        const std::string r = q.t(0);
        if (r != "ok") out.problems.push_back(label + ": " + r);
      }
    } catch (const std::exception& e) {
      out.problems.push_back(label + ": " + e.what());
    }
  };
  rows("PRAGMA integrity_check", "integrity_check");
  rows("SELECT rtreecheck('images_rtree')", "R*Tree");
  auto orphans = [&](const std::string& sql, const std::string& what) {
    try {
      Stmt q(db_, sql, failer);
      while (q.step()) out.problems.push_back(what + " " + std::to_string(q.i(0)));
    } catch (const std::exception& e) {
      out.problems.push_back(what + ": " + e.what());
    }
  };
  orphans("SELECT id FROM images_rtree WHERE id NOT IN (SELECT id FROM images)",
          "orphan: R*Tree entry without a view, id");
  orphans("SELECT id FROM images WHERE id NOT IN (SELECT id FROM images_rtree)",
          "orphan: view without an R*Tree entry, id");
  orphans("SELECT DISTINCT image_id FROM derived WHERE image_id NOT IN (SELECT id FROM images)",
          "orphan: derived data of no view, image id");
  orphans("SELECT id FROM image_data WHERE id NOT IN (SELECT id FROM images)",
          "orphan: image bytes of no view, id");
  orphans("SELECT id FROM images WHERE id NOT IN (SELECT id FROM image_data)",
          "view without image bytes, id");
  std::int64_t total = 0;
  {
    Stmt q(db_, "SELECT count(*) FROM images", failer);
    if (q.step()) total = q.i(0);
  }
  try {
    Stmt q(db_,
           "SELECT i.id, i.width, i.height, i.is_panorama, d.jpeg FROM images i JOIN image_data d ON "
           "d.id = i.id ORDER BY i.id",
           failer);
    while (q.step()) {
      const std::int64_t id = q.i(0);
      std::string why;
      const cv::Mat img = decodeViewBlob(q.t(4), std::int64_t{1} << 28, &why);
      if (img.empty()) {
        out.problems.push_back("view " + std::to_string(id) + ": undecodable image: " + why);
      } else if (img.cols != q.i(1) || img.rows != q.i(2)) {
        out.problems.push_back("view " + std::to_string(id) + ": image is " + std::to_string(img.cols) + "x" +
                               std::to_string(img.rows) + ", the row says " + std::to_string(q.i(1)) + "x" +
                               std::to_string(q.i(2)));
      } else if (q.i(3) != 0 && img.cols != 2 * img.rows) {
        out.problems.push_back("view " + std::to_string(id) + ": panorama is not 2:1");
      }
      ++out.images_checked;
      if (progress) progress(out.images_checked, total);
    }
  } catch (const std::exception& e) {
    out.problems.push_back(std::string("reading the views: ") + e.what());
  }
  return out;
}

}  // namespace sd
