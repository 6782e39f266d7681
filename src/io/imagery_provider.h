#pragma once
// What the network imagery providers (Street View: io/streetview_provider.h, Mapillary:
// io/mapillary_provider.h) have in common: they only ever fill an imagery store (io/imagery_store.h), never
// answer a live request themselves, so every view is fetched once. `safedrive db fetch-gsv` and
// `fetch-mapillary` walk a route through one ImageryProvider (app/cmd_db.cpp).
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "io/imagery_store.h"
#include "io/pose_log.h"

namespace sd {

/// Where a view is wanted: a point of a route, looking along it, with the live camera's fov and size.
struct ProviderRequest {
  double lat_deg = 0, lon_deg = 0;
  double heading_deg = 0, pitch_deg = 0;
  double fov_deg = 60;  ///< horizontal fov of the live camera
  int width = 640, height = 480;
};

enum class FetchStatus {
  kStored,     ///< new views fetched and stored
  kAlready,    ///< what the service has here is stored already: nothing fetched
  kNoImagery,  ///< the service has nothing here (Street View ZERO_RESULTS / NOT_FOUND, no Mapillary image)
  kFailed,     ///< this point failed (network, 5xx after retries, a bad image): others may work
  kDenied,     ///< the key or token is refused (REQUEST_DENIED, 401/403): no point will work
  kOverQuota,  ///< OVER_QUERY_LIMIT / 429 after the retries: no point will work for now
};
const char* fetchStatusName(FetchStatus s);

struct FetchOutcome {
  FetchStatus status = FetchStatus::kFailed;
  int stored = 0;       ///< views stored by this call
  int already = 0;      ///< views found stored already
  std::string message;  ///< what happened, for the user (never holds a key or token)
};

/// A FetchOutcome with no views counted: a status and its message.
inline FetchOutcome fetchOutcome(FetchStatus status, std::string message) {
  FetchOutcome o;
  o.status = status;
  o.message = std::move(message);
  return o;
}

class ImageryProvider {
 public:
  virtual ~ImageryProvider() = default;
  /// Fetches what the service has for the request that the store lacks, and stores it. Never throws for a
  /// network or service failure (the outcome says it); throws only for a store that cannot be written.
  virtual FetchOutcome fetchInto(const ProviderRequest& req, ImageryStore& store) = 0;
  /// "gsv", "mapillary": the source field of the views it stores.
  virtual std::string source() const = 0;
  /// HTTP requests made so far (every attempt).
  virtual long long requests() const = 0;
  /// The service and its base URL as messages name it ("Street View (https://...)"), never a key or token.
  virtual std::string describe() const = 0;
};

/// A route's points every `every_m` metres along it (the first fix, then one each time the distance along
/// the track reaches a multiple of every_m, interpolated between fixes), each looking along the track: the
/// bearing of the segment it lies on (a route is planned or driven forwards; a GPX track has no heading).
/// Throws std::runtime_error for every_m <= 0 or a log without fixes.
struct RoutePoint {
  double lat_deg = 0, lon_deg = 0, heading_deg = 0;
};
std::vector<RoutePoint> sampleRoute(const PoseLog& log, double every_m);

/// Checks fetched image bytes before they are stored: a JPEG (its header read without decoding), no more
/// than max_pixels by its header (refused undecoded), complete and decodable. Returns "" and the size, or
/// what is wrong.
std::string checkFetchedJpeg(const std::string& bytes, double max_pixels, int* width, int* height);

struct HttpResponse;
/// The outcome of a failed exchange: a transport error or a timeout (kFailed), 401/403 (kDenied, the
/// credential in $credential_env refused), 429 after the retries (kOverQuota), 404 (kNoImagery), other
/// statuses (kFailed). `what` names the request.
FetchOutcome httpFailureOutcome(const HttpResponse& r, const std::string& what,
                                const std::string& credential_env);

/// The secret in environment variable `name`, or "" when unset or empty. Never logged.
std::string secretFromEnv(const std::string& name);

}  // namespace sd
