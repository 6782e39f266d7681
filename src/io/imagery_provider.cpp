#include "io/imagery_provider.h"

#include <cstdlib>
#include <stdexcept>

#include "core/geodesy.h"
#include "io/http_client.h"

namespace sd {

const char* fetchStatusName(FetchStatus s) {
  switch (s) {
    case FetchStatus::kStored:
      return "stored";
    case FetchStatus::kAlready:
      return "already stored";
    case FetchStatus::kNoImagery:
      return "no imagery";
    case FetchStatus::kFailed:
      return "failed";
    case FetchStatus::kDenied:
      return "denied";
    case FetchStatus::kOverQuota:
      return "over quota";
  }
  return "?";
}

std::vector<RoutePoint> sampleRoute(const PoseLog& log, double every_m) {
  if (!(every_m > 0)) throw std::runtime_error("route: the spacing must be > 0 m");
  const auto& s = log.samples;
  if (s.empty()) throw std::runtime_error(log.source + ": the route has no fix");
  std::vector<RoutePoint> out;
  // The bearing of the first segment that moves, for points before any movement.
  auto bearingFrom = [&](std::size_t i) -> double {
    for (std::size_t j = i; j + 1 < s.size(); ++j)
      if (distanceM(s[j].lat_deg, s[j].lon_deg, s[j + 1].lat_deg, s[j + 1].lon_deg) > 0.01)
        return bearingDeg(s[j].lat_deg, s[j].lon_deg, s[j + 1].lat_deg, s[j + 1].lon_deg);
    return s[i].heading_deg.value_or(0.0);
  };
  out.push_back({s[0].lat_deg, s[0].lon_deg, bearingFrom(0)});
  double along = 0, next = every_m;
  for (std::size_t i = 0; i + 1 < s.size(); ++i) {
    const double len = distanceM(s[i].lat_deg, s[i].lon_deg, s[i + 1].lat_deg, s[i + 1].lon_deg);
    if (len <= 0.01) continue;
    const double bearing = bearingDeg(s[i].lat_deg, s[i].lon_deg, s[i + 1].lat_deg, s[i + 1].lon_deg);
    while (next <= along + len) {
      const LatLon p = interpolateGeodesic(s[i].lat_deg, s[i].lon_deg, s[i + 1].lat_deg, s[i + 1].lon_deg,
                                           (next - along) / len);
      out.push_back({p.lat_deg, p.lon_deg, bearing});
      next += every_m;
    }
    along += len;
  }
  return out;
}

std::string checkFetchedJpeg(const std::string& bytes, double max_pixels, int* width, int* height) {
  const auto* d = reinterpret_cast<const std::uint8_t*>(bytes.data());
  int w = 0, h = 0;
  if (!jpegSize(d, bytes.size(), &w, &h))
    return "the answer is no JPEG (" + std::to_string(bytes.size()) + " bytes)";
  if (static_cast<double>(w) * h > max_pixels)
    return "the JPEG's header claims " + std::to_string(w) + "x" + std::to_string(h) +
           " pixels, above the limit of " + std::to_string(static_cast<long long>(max_pixels)) +
           " (not decoded)";
  std::string why;
  if (decodeViewBlob(bytes, static_cast<std::int64_t>(max_pixels), &why).empty()) return why;
  *width = w;
  *height = h;
  return {};
}

FetchOutcome httpFailureOutcome(const HttpResponse& r, const std::string& what,
                                const std::string& credential_env) {
  FetchOutcome o;
  const std::string tries = std::to_string(r.attempts) + (r.attempts == 1 ? " attempt" : " attempts");
  if (!r.error.empty()) {
    o.status = FetchStatus::kFailed;
    o.message = what + ": " + r.error + " (" + tries + ")";
  } else if (r.status == 401 || r.status == 403) {
    o.status = FetchStatus::kDenied;
    o.message = what + ": HTTP " + std::to_string(r.status) + ": the service refuses the credential in $" +
                credential_env;
  } else if (r.status == 429) {
    o.status = FetchStatus::kOverQuota;
    o.message =
        what + ": HTTP 429 (too many requests) after " + tries + ": the quota is used up; try again later";
  } else if (r.status == 404) {
    o.status = FetchStatus::kNoImagery;
    o.message = what + ": HTTP 404: no imagery here";
  } else {
    o.status = FetchStatus::kFailed;
    o.message = what + ": HTTP " + std::to_string(r.status) + " (" + tries + ")";
  }
  return o;
}

std::string secretFromEnv(const std::string& name) {
  const char* v = name.empty() ? nullptr : std::getenv(name.c_str());
  return v ? std::string(v) : std::string();
}

}  // namespace sd
