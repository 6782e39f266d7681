#pragma once
// The imagery store: one SQLite file holding database views (JPEG blobs) with their pose, camera and
// provenance, an R*Tree on position, and derived data (features, lane masks) cached under the parameters
// that produced them.
//
// Schema (version kSchemaVersion; PRAGMA application_id = kApplicationId, PRAGMA user_version = version):
//   images(id INTEGER PRIMARY KEY, lat, lon, alt, heading, pitch, roll, camera_height_m, fov_deg,
//          fx, fy, cx, cy, width, height, is_panorama, captured_at_ms, source, source_key, licence,
//          UNIQUE(source, source_key))
//   image_data(id PRIMARY KEY REFERENCES images, jpeg BLOB)   the bytes apart, so position queries stay small
//   images_rtree  R*Tree (id, min_lat, max_lat, min_lon, max_lon), kept by triggers on images
//   derived(image_id, kind, params_key, data BLOB, PRIMARY KEY(image_id, kind, params_key))
//   meta(key PRIMARY KEY, value)  'created_by', 'created_at'
// WAL journal; writes go through Batch (one transaction per batch of views), so a crash loses at most the
// batch that was open. Opening an older store migrates it in one transaction; a newer one is refused.
//
// Every error is a std::runtime_error that names the file and what is wrong ("not a SafeDrive imagery store",
// "schema version 7 is newer than this safedrive (2)", "corrupt: ...").
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace sd {

/// One stored view with everything known about it. The JPEG bytes are the stored pixels.
struct StoredView {
  std::int64_t id = 0;  ///< row id (assigned on insert)
  double lat_deg = 0, lon_deg = 0;
  double alt_m = 0;  ///< GPS altitude above the ellipsoid (never the camera's height above the road)
  double heading_deg = 0, pitch_deg = 0, roll_deg = 0;
  double camera_height_m = 0;             ///< the camera above the road, its own field; 0 = unknown
  double fov_deg = 0;                     ///< horizontal field of view (perspective frames); 0 for panoramas
  double fx = 0, fy = 0, cx = 0, cy = 0;  ///< intrinsics when known (0 = derive from fov)
  int width = 0, height = 0;              ///< pixel size of the JPEG
  bool panorama = false;                  ///< equirectangular 360 x 180 degrees, column W/2 = heading
  std::int64_t captured_at_ms = 0;        ///< Unix time in ms; 0 = unknown
  std::string source;                     ///< provider or drive ("drive:clear.mp4", "folder", "gsv")
  std::string source_key;                 ///< identity within the source (frame index, file, pano_id)
  std::string licence;                    ///< licence or copyright line
  std::string jpeg;                       ///< the image bytes (JPEG)
};

/// Counts, extent and sources of a store.
struct StoreInfo {
  std::int64_t images = 0, panoramas = 0, derived = 0;
  double min_lat = 0, max_lat = 0, min_lon = 0, max_lon = 0;
  std::vector<std::pair<std::string, std::int64_t>> sources;  ///< (source, images)
  int schema_version = 0;
  std::int64_t bytes = 0;  ///< size of the JPEG blobs
};

/// Result of check(): empty problems = healthy.
struct StoreCheck {
  std::vector<std::string> problems;
  std::int64_t images_checked = 0;
};

/// Width and height from a JPEG's SOF header without decoding it; false when the bytes are no JPEG or the
/// header is cut short. Safe on any input (fuzzable).
bool jpegSize(const std::uint8_t* data, std::size_t size, int* width, int* height);

/// Decodes a stored blob to BGR8. Refuses (empty Mat, *why set) bytes that are no JPEG, a header claiming
/// more than max_pixels, or bytes the decoder rejects. Safe on any input (fuzzable).
cv::Mat decodeViewBlob(const std::string& bytes, std::int64_t max_pixels, std::string* why);

/// Keypoints + descriptors in the derived table: "SDF1", count, points (float x, y), descriptor type, rows,
/// cols, data. decodeFeatures refuses malformed bytes (false, *why set); safe on any input (fuzzable).
std::string encodeFeatures(const std::vector<cv::Point2f>& points, const cv::Mat& descriptors);
bool decodeFeatures(const std::string& bytes, std::vector<cv::Point2f>* points, cv::Mat* descriptors,
                    std::string* why);

class ImageryStore {
 public:
  static constexpr int kSchemaVersion = 2;
  static constexpr std::int32_t kApplicationId = 0x53445644;  // "SDVD"

  enum class Mode { kReadOnly, kReadWrite, kCreate };
  /// Opens (kCreate: creates when missing) the store at path; migrates an older schema (not in kReadOnly).
  /// Throws std::runtime_error naming the file and what is wrong.
  explicit ImageryStore(const std::string& path, Mode mode = Mode::kReadOnly);
  /// A read-only store over the bytes of a store file (for fuzzing the reader). Throws like the constructor.
  static std::unique_ptr<ImageryStore> fromBytes(const std::string& bytes, const std::string& name);
  ~ImageryStore();
  ImageryStore(const ImageryStore&) = delete;
  ImageryStore& operator=(const ImageryStore&) = delete;

  const std::string& path() const { return path_; }
  int schemaVersion() const { return version_; }

  /// True when the file starts like an SQLite database (the test for `--db`: a store or a folder).
  static bool looksLikeStore(const std::string& path);

  /// Writes views in transactions of batch_size: a crash loses at most the open batch. add() ignores a view
  /// whose (source, source_key) is stored already and returns false for it.
  class Batch {
   public:
    Batch(ImageryStore& store, int batch_size);
    ~Batch();  ///< commits what is pending (errors are swallowed here; call commit() to see them)
    bool add(const StoredView& v);
    void commit();  ///< commits the open batch now
    int committedBatches() const { return batches_; }
    /// Called after each commit with the number of batches committed so far (progress, tests).
    std::function<void(int)> on_commit;

   private:
    ImageryStore& s_;
    int size_, pending_ = 0, batches_ = 0;
  };

  /// Inserts one view in its own transaction; returns its id (0 when (source, source_key) was stored).
  std::int64_t insert(const StoredView& v);
  /// True when a view with this (source, source_key) is stored.
  bool contains(const std::string& source, const std::string& source_key) const;

  /// All fields of one view, with or without its bytes. nullopt when no such id.
  std::optional<StoredView> get(std::int64_t id, bool with_jpeg = true) const;
  /// Ids of views (no bytes loaded) whose position lies in the box, by the R*Tree, in id order.
  std::vector<StoredView> inBox(double min_lat, double max_lat, double min_lon, double max_lon) const;
  /// Views within radius_m of (lat, lon) (geodesic distance), looking within heading_window_deg of
  /// heading_deg (panoramas always qualify; heading_window_deg >= 180 = any heading), nearest first,
  /// without their bytes.
  std::vector<StoredView> near(double lat_deg, double lon_deg, double radius_m, double heading_deg = 0,
                               double heading_window_deg = 180) const;
  /// Views (no bytes) in a box that holds the disc of radius_m around (lat, lon): a superset of near()'s
  /// answer without its distance computations, in id order.
  std::vector<StoredView> aroundBox(double lat_deg, double lon_deg, double radius_m) const;
  /// Every view without its bytes, in id order.
  std::vector<StoredView> all() const;
  std::int64_t count() const;
  /// The lowest id (0 when empty).
  std::int64_t firstId() const;

  /// Derived data of a view under the parameters that produced it; nullopt when absent (or made with other
  /// parameters: a changed config misses, so its data is made again).
  std::optional<std::string> derived(std::int64_t image_id, const std::string& kind,
                                     const std::string& params_key) const;
  /// Stores derived data and drops the same kind made with any other parameters for that view.
  void putDerived(std::int64_t image_id, const std::string& kind, const std::string& params_key,
                  const std::string& data);

  StoreInfo info() const;
  /// integrity_check, R*Tree consistency, orphans (R*Tree rows or derived data without a view, views
  /// without an R*Tree row), and every blob decoded (progress(done, total) called along).
  StoreCheck check(const std::function<void(std::int64_t, std::int64_t)>& progress = {}) const;

  /// The raw connection (tests that build old or damaged stores).
  sqlite3* handle() const { return db_; }

 private:
  ImageryStore() = default;
  void openPath(Mode mode);
  void setUp(Mode mode);
  void createSchema();
  void migrate(int from);
  void exec(const std::string& sql) const;
  [[noreturn]] void fail(const std::string& what) const;
  std::string err() const;
  std::vector<StoredView> query(const std::string& sql, const std::vector<double>& args) const;
  void begin();
  void commitTx();
  std::int64_t insertLocked(const StoredView& v);

  std::string path_;
  sqlite3* db_ = nullptr;
  int version_ = 0;
  bool in_tx_ = false;
  bool memory_ = false;  // fromBytes: no file behind it
  mutable std::recursive_mutex mu_;
};

}  // namespace sd
