#include "io/streetview_provider.h"

#include <openssl/evp.h>
#include <openssl/hmac.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "core/geodesy.h"
#include "core/time.h"
#include "io/poses/pose_reader.h"

namespace sd {

std::string StreetViewOptions::check() const {
  if (std::string why = checkHttp(base_url); !why.empty()) return why;
  if (key_env.empty()) return "key_env must name an environment variable";
  if (!(radius_m > 0)) return "radius_m must be > 0";
  if (max_side_px < 16 || max_side_px > 640) return "max_side_px must be in [16, 640] (the API's limit)";
  if (!(heading_step_deg >= 0 && heading_step_deg <= 90)) return "heading_step_deg must be in [0, 90]";
  if (!(max_pixels >= 4096)) return "max_pixels must be >= 4096";
  return {};
}

std::string base64UrlEncode(const std::string& bytes) {
  std::string out(4 * ((bytes.size() + 2) / 3) + 1, '\0');
  const int n =
      EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                      reinterpret_cast<const unsigned char*>(bytes.data()), static_cast<int>(bytes.size()));
  out.resize(static_cast<std::size_t>(n));
  for (char& c : out) c = c == '+' ? '-' : c == '/' ? '_' : c;
  return out;
}

std::string base64UrlDecode(const std::string& text) {
  std::string t = text;
  for (char& c : t) c = c == '-' ? '+' : c == '_' ? '/' : c;
  while (t.size() % 4) t += '=';
  for (char c : t)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '/' || c == '='))
      throw std::runtime_error("not base64");
  std::string out(t.size() / 4 * 3, '\0');
  const int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                reinterpret_cast<const unsigned char*>(t.data()), static_cast<int>(t.size()));
  if (n < 0) throw std::runtime_error("not base64");
  std::size_t pad = 0;  // EVP_DecodeBlock keeps the padding's zero bytes
  for (std::size_t i = t.size(); i > 0 && t[i - 1] == '='; --i) ++pad;
  out.resize(static_cast<std::size_t>(n) - std::min<std::size_t>(pad, static_cast<std::size_t>(n)));
  return out;
}

std::string signGoogleUrl(const std::string& path_and_query, const std::string& secret_b64) {
  std::string key;
  try {
    key = base64UrlDecode(secret_b64);
  } catch (const std::exception&) {
    throw std::runtime_error("Street View: the URL signing secret is not URL-safe base64");
  }
  if (key.empty()) throw std::runtime_error("Street View: the URL signing secret is empty");
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (!HMAC(EVP_sha1(), key.data(), static_cast<int>(key.size()),
            reinterpret_cast<const unsigned char*>(path_and_query.data()), path_and_query.size(), md, &len))
    throw std::runtime_error("Street View: HMAC-SHA1 failed");
  return base64UrlEncode(std::string(reinterpret_cast<const char*>(md), len));
}

StreetViewProvider::StreetViewProvider(StreetViewOptions options)
    : opt_(std::move(options)), http_(opt_.http()) {
  if (const std::string why = opt_.check(); !why.empty()) throw std::runtime_error("streetview: " + why);
  key_ = secretFromEnv(opt_.key_env);
  if (key_.empty())
    throw std::runtime_error("Street View: no API key: set the environment variable " + opt_.key_env +
                             " (the key is read from there only, never from a file or a flag)");
  secret_ = secretFromEnv(opt_.secret_env);
  http_.addSecret(key_);
  if (!secret_.empty()) {
    http_.addSecret(secret_);
    signGoogleUrl("/check", secret_);  // a secret that does not decode fails here, not at the first point
  }
}

std::string StreetViewProvider::url(const std::string& endpoint, const std::string& query) const {
  std::string u = opt_.base_url;
  while (!u.empty() && u.back() == '/') u.pop_back();
  u += endpoint + "?" + query + "&key=" + HttpClient::escape(key_);
  if (!secret_.empty()) {
    // The signed part is the path and query: everything after scheme://host[:port].
    const std::size_t host = u.find("://") + 3;
    const std::size_t path = u.find('/', host);
    u += "&signature=" + signGoogleUrl(path == std::string::npos ? "/" : u.substr(path), secret_);
  }
  return u;
}

struct StreetViewProvider::Metadata {
  std::string pano_id, copyright, date;
  double lat = 0, lon = 0;
};

namespace {

std::string fmt(const char* f, double a, double b) {
  char buf[96];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

// "YYYY-MM" (or "YYYY") to Unix ms at the first of the month; 0 when it is neither.
std::int64_t monthToMs(const std::string& d) {
  int y = 0, m = 1;
  if (std::sscanf(d.c_str(), "%d-%d", &y, &m) < 1 || y < 1900 || m < 1 || m > 12) return 0;
  return poses_detail::daysFromCivil(y, m, 1) * 86'400'000LL;
}

void waitBackoff(const StreetViewOptions& o, int attempt) {
  const double w = std::min(o.backoff_max_s, o.backoff_s * std::pow(2.0, attempt));
  std::this_thread::sleep_for(std::chrono::duration<double>(w));
}

}  // namespace

FetchOutcome StreetViewProvider::metadata(const ProviderRequest& req, Metadata* m) {
  const std::string where = fmt("%.7f,%.7f", req.lat_deg, req.lon_deg);
  const std::string what = "Street View metadata at " + where;
  std::string q =
      "location=" + where + "&radius=" + std::to_string(static_cast<int>(std::lround(opt_.radius_m)));
  if (opt_.outdoor_only) q += "&source=outdoor";
  const std::string u = url("/metadata", q);
  for (int attempt = 0;; ++attempt) {
    const HttpResponse r = http_.get(u, "gsv metadata");
    if (!r.ok()) return httpFailureOutcome(r, what, opt_.key_env);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(r.body);
    } catch (const std::exception&) {
      return fetchOutcome(FetchStatus::kFailed, what + ": the answer is not JSON");
    }
    if (!j.is_object() || !j.contains("status") || !j["status"].is_string())
      return fetchOutcome(FetchStatus::kFailed, what + ": the answer has no status");
    const std::string status = j["status"];
    const std::string detail =
        j.contains("error_message") && j["error_message"].is_string()
            ? " (the service says: " + http_.redact(j["error_message"].get<std::string>()) + ")"
            : "";
    if (status == "OK") {
      if (!j.contains("pano_id") || !j["pano_id"].is_string() || j["pano_id"].get<std::string>().empty())
        return fetchOutcome(FetchStatus::kFailed, what + ": status OK without a pano_id");
      m->pano_id = j["pano_id"];
      m->lat = req.lat_deg;
      m->lon = req.lon_deg;
      if (j.contains("location") && j["location"].is_object()) {
        const auto& l = j["location"];
        if (l.contains("lat") && l["lat"].is_number() && l.contains("lng") && l["lng"].is_number()) {
          m->lat = l["lat"];
          m->lon = l["lng"];
        }
      }
      if (j.contains("copyright") && j["copyright"].is_string()) m->copyright = j["copyright"];
      if (j.contains("date") && j["date"].is_string()) m->date = j["date"];
      return fetchOutcome(FetchStatus::kStored, "");
    }
    if (status == "ZERO_RESULTS")
      return fetchOutcome(FetchStatus::kNoImagery, what + ": ZERO_RESULTS: no Street View panorama within " +
                                                       std::to_string(std::lround(opt_.radius_m)) + " m");
    if (status == "NOT_FOUND")
      return fetchOutcome(FetchStatus::kNoImagery,
                          what + ": NOT_FOUND: the location could not be found (no panorama there)" + detail);
    if (status == "REQUEST_DENIED")
      return fetchOutcome(FetchStatus::kDenied,
                          what + ": REQUEST_DENIED: the API key in $" + opt_.key_env +
                              " is invalid or the Street View Static API is not enabled "
                              "for its project" +
                              (secret_.empty() ? "" : ", or the URL signature is wrong") + detail);
    if (status == "OVER_QUERY_LIMIT" || status == "UNKNOWN_ERROR") {
      if (attempt < opt_.retries) {
        waitBackoff(opt_, attempt);
        continue;
      }
      if (status == "OVER_QUERY_LIMIT")
        return fetchOutcome(FetchStatus::kOverQuota,
                            what + ": OVER_QUERY_LIMIT after " + std::to_string(attempt + 1) +
                                " attempts: the key's quota is used up; try again later" + detail);
      return fetchOutcome(FetchStatus::kFailed, what + ": UNKNOWN_ERROR (a server error) after " +
                                                    std::to_string(attempt + 1) + " attempts" + detail);
    }
    if (status == "INVALID_REQUEST")
      return fetchOutcome(FetchStatus::kFailed, what + ": INVALID_REQUEST (a bad parameter)" + detail);
    return fetchOutcome(FetchStatus::kFailed, what + ": unexpected status '" + http_.redact(status) + "'");
  }
}

FetchOutcome StreetViewProvider::fetchInto(const ProviderRequest& req, ImageryStore& store) {
  Metadata m;
  FetchOutcome o = metadata(req, &m);
  if (o.status != FetchStatus::kStored) return o;

  // The live camera's aspect, at most max_side_px per side; fov and angles as the API accepts them.
  const double aspect =
      req.height > 0 && req.width > 0 ? static_cast<double>(req.width) / req.height : 4.0 / 3;
  int w = opt_.max_side_px, h = static_cast<int>(std::lround(w / aspect));
  if (h > opt_.max_side_px) {
    h = opt_.max_side_px;
    w = static_cast<int>(std::lround(h * aspect));
  }
  if (req.width > 0 && req.width < w) {  // never larger than the live camera's frames
    w = req.width;
    h = std::max(1, static_cast<int>(std::lround(w / aspect)));
  }
  const double fov = std::clamp(req.fov_deg, 10.0, 120.0);
  double heading = wrap360(req.heading_deg);
  if (opt_.heading_step_deg > 0)
    heading = wrap360(std::round(heading / opt_.heading_step_deg) * opt_.heading_step_deg);
  const double pitch = std::clamp(req.pitch_deg, -90.0, 90.0);
  char key[256];
  std::snprintf(key, sizeof key, "%s h=%.1f p=%.1f f=%.1f %dx%d", m.pano_id.c_str(), heading, pitch, fov, w,
                h);
  if (store.contains(kSource, key)) {
    o.status = FetchStatus::kAlready;
    o.already = 1;
    o.message = "panorama " + m.pano_id + " is stored at these angles already";
    return o;
  }

  char q[256];
  std::snprintf(q, sizeof q, "size=%dx%d&pano=%s&heading=%.1f&pitch=%.1f&fov=%.1f&return_error_code=true", w,
                h, HttpClient::escape(m.pano_id).c_str(), heading, pitch, fov);
  const std::string what = "Street View image of panorama " + m.pano_id;
  ++image_requests_;
  const HttpResponse r = http_.get(url("", q), "gsv image");
  if (!r.ok()) return httpFailureOutcome(r, what, opt_.key_env);
  int jw = 0, jh = 0;
  if (const std::string why = checkFetchedJpeg(r.body, opt_.max_pixels, &jw, &jh); !why.empty())
    return fetchOutcome(FetchStatus::kFailed, what + ": " + why);

  StoredView v;
  v.lat_deg = m.lat;
  v.lon_deg = m.lon;
  v.heading_deg = heading;
  v.pitch_deg = pitch;
  v.fov_deg = fov;
  v.width = jw;
  v.height = jh;
  v.captured_at_ms = monthToMs(m.date);
  v.source = kSource;
  v.source_key = key;
  v.licence = m.copyright.empty() ? opt_.licence : m.copyright;
  v.jpeg = r.body;
  if (store.insert(v) == 0) {
    o.status = FetchStatus::kAlready;
    o.already = 1;
    o.message = "panorama " + m.pano_id + " is stored at these angles already";
    return o;
  }
  o.status = FetchStatus::kStored;
  o.stored = 1;
  o.message = "panorama " + m.pano_id + fmt(" at %.6f,%.6f", m.lat, m.lon) + " stored";
  return o;
}

}  // namespace sd
