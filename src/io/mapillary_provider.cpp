#include "io/mapillary_provider.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "core/geodesy.h"

namespace sd {

std::string MapillaryOptions::check() const {
  if (std::string why = checkHttp(base_url); !why.empty()) return why;
  if (token_env.empty()) return "token_env must name an environment variable";
  if (!(search_radius_m > 0 && search_radius_m <= 1000)) return "search_radius_m must be in (0, 1000]";
  if (!(max_heading_diff_deg > 0 && max_heading_diff_deg <= 180))
    return "max_heading_diff_deg must be in (0, 180]";
  if (max_per_point < 1) return "max_per_point must be >= 1";
  if (limit < 1 || limit > 2000) return "limit must be in [1, 2000] (the API's limit)";
  if (max_pages < 1 || max_pages > 100) return "max_pages must be in [1, 100]";
  if (!(default_fov_deg == 0 || (default_fov_deg > 1 && default_fov_deg < 179)))
    return "default_fov_deg must be 0 or in (1, 179)";
  if (!(max_pixels >= 4096)) return "max_pixels must be >= 4096";
  return {};
}

MapillaryProvider::MapillaryProvider(MapillaryOptions options)
    : opt_(std::move(options)), http_(opt_.http()) {
  if (const std::string why = opt_.check(); !why.empty()) throw std::runtime_error("mapillary: " + why);
  token_ = secretFromEnv(opt_.token_env);
  if (token_.empty())
    throw std::runtime_error("Mapillary: no access token: set the environment variable " + opt_.token_env +
                             " (the token is read from there only, never from a file or a flag)");
  http_.addSecret(token_);
}

namespace {

struct Candidate {
  std::string id, thumb;
  double lat = 0, lon = 0, heading = 0, distance = 0, fov = 0;
  std::int64_t captured_at_ms = 0;
  bool pano = false;
};

double num(const nlohmann::json& j, const char* k, double otherwise) {
  return j.contains(k) && j[k].is_number() ? j[k].get<double>() : otherwise;
}

}  // namespace

FetchOutcome MapillaryProvider::fetchInto(const ProviderRequest& req, ImageryStore& store) {
  const double r = opt_.search_radius_m;
  const LatLon n = destination(req.lat_deg, req.lon_deg, 0, r),
               e = destination(req.lat_deg, req.lon_deg, 90, r);
  const double dlat = n.lat_deg - req.lat_deg, dlon = e.lon_deg - req.lon_deg;
  char bbox[160];
  std::snprintf(bbox, sizeof bbox, "%.7f,%.7f,%.7f,%.7f", req.lon_deg - dlon, req.lat_deg - dlat,
                req.lon_deg + dlon, req.lat_deg + dlat);
  char where[64];
  std::snprintf(where, sizeof where, "%.7f,%.7f", req.lat_deg, req.lon_deg);
  const std::string what = std::string("Mapillary image search at ") + where;
  std::string u = opt_.base_url;
  while (!u.empty() && u.back() == '/') u.pop_back();
  u += "/images?access_token=" + HttpClient::escape(token_) + "&bbox=" + bbox +
       "&fields=id,computed_geometry,computed_compass_angle,captured_at,thumb_1024_url,is_pano,camera_"
       "parameters"
       "&limit=" +
       std::to_string(opt_.limit);
  // The search, page after page through paging.next (same origin only: the token goes with the link).
  std::vector<nlohmann::json> items;
  std::string paging_note;
  const std::string origin = urlOrigin(opt_.base_url);
  std::vector<std::string> visited;
  for (std::string next = u; !next.empty();) {
    const int page = static_cast<int>(visited.size()) + 1;
    visited.push_back(next);
    ++search_pages_;
    const HttpResponse resp = http_.get(next, "mapillary search");
    const std::string pwhat = page == 1 ? what : what + " (page " + std::to_string(page) + ")";
    next.clear();
    if (!resp.ok()) {
      FetchOutcome f = httpFailureOutcome(resp, pwhat, opt_.token_env);
      if (page == 1 || f.status == FetchStatus::kDenied || f.status == FetchStatus::kOverQuota) {
        f.message = http_.redact(f.message);
        return f;
      }
      paging_note = "; " + f.message + ": the earlier pages' images used";
      break;
    }
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(resp.body);
    } catch (const std::exception&) {
      if (page == 1) return fetchOutcome(FetchStatus::kFailed, what + ": the answer is not JSON");
      paging_note = "; " + pwhat + ": the answer is not JSON: the earlier pages' images used";
      break;
    }
    if (!j.is_object() || !j.contains("data") || !j["data"].is_array()) {
      if (page == 1) return fetchOutcome(FetchStatus::kFailed, what + ": the answer has no \"data\" array");
      paging_note = "; " + pwhat + ": the answer has no \"data\" array: the earlier pages' images used";
      break;
    }
    for (auto& it : j["data"]) items.push_back(std::move(it));
    if (!j.contains("paging") || !j["paging"].is_object() || !j["paging"].contains("next") ||
        !j["paging"]["next"].is_string() || j["data"].empty())
      break;
    std::string link = j["paging"]["next"];
    if (urlOrigin(link) != origin) {
      paging_note = "; the next page's link leaves " + origin + " (" + http_.redact(urlOrigin(link)) +
                    "): not followed, so the token does not go there";
      break;
    }
    if (link.find("access_token=") == std::string::npos)
      link += (link.find('?') == std::string::npos ? "?" : "&") + std::string("access_token=") +
              HttpClient::escape(token_);
    if (std::find(visited.begin(), visited.end(), link) != visited.end()) {
      paging_note = "; the next page's link repeats an earlier page: paging stopped";
      break;
    }
    if (page >= opt_.max_pages) {
      paging_note = "; more pages than max_pages (" + std::to_string(opt_.max_pages) + "): the rest not read";
      break;
    }
    next = std::move(link);
  }

  std::vector<Candidate> cands;
  std::set<std::string> ids;  // pages may overlap: each image once
  int skipped_fov = 0;
  for (const auto& it : items) {
    if (!it.is_object() || !it.contains("id") || !it.contains("thumb_1024_url") ||
        !it["thumb_1024_url"].is_string())
      continue;
    Candidate c;
    c.id = it["id"].is_string() ? it["id"].get<std::string>() : it["id"].dump();
    if (!ids.insert(c.id).second) continue;
    c.thumb = it["thumb_1024_url"];
    const auto& g = it.contains("computed_geometry") ? it["computed_geometry"] : nlohmann::json();
    if (!g.is_object() || !g.contains("coordinates") || !g["coordinates"].is_array() ||
        g["coordinates"].size() < 2 || !g["coordinates"][0].is_number() || !g["coordinates"][1].is_number())
      continue;
    c.lon = g["coordinates"][0];
    c.lat = g["coordinates"][1];
    c.heading = wrap360(num(it, "computed_compass_angle", 0));
    c.captured_at_ms = static_cast<std::int64_t>(num(it, "captured_at", 0));
    c.pano = it.contains("is_pano") && it["is_pano"].is_boolean() && it["is_pano"].get<bool>();
    c.distance = distanceM(req.lat_deg, req.lon_deg, c.lat, c.lon);
    if (c.distance > r) continue;
    if (c.pano) {
      if (!opt_.panoramas) continue;
    } else {
      if (std::abs(wrap180(c.heading - req.heading_deg)) > opt_.max_heading_diff_deg) continue;
      // camera_parameters [focal, k1, k2], focal relative to the larger side; the thumbnail keeps the aspect.
      const auto& cp = it.contains("camera_parameters") ? it["camera_parameters"] : nlohmann::json();
      if (cp.is_array() && !cp.empty() && cp[0].is_number() && cp[0].get<double>() > 0)
        c.fov = cp[0].get<double>();  // resolved against the image size once it is downloaded
      else if (opt_.default_fov_deg > 0)
        c.fov = -opt_.default_fov_deg;  // negative: already degrees
      else {
        ++skipped_fov;
        continue;
      }
    }
    cands.push_back(std::move(c));
  }
  std::sort(cands.begin(), cands.end(), [](const auto& a, const auto& b) { return a.distance < b.distance; });

  FetchOutcome o;
  std::string failures;
  int failed = 0;
  // The max_per_point nearest candidates, stored or not: a second pass over a point fetches nothing new.
  for (const auto& c : cands) {
    if (o.stored + o.already + failed >= opt_.max_per_point) break;
    if (store.contains(kSource, c.id)) {
      ++o.already;
      continue;
    }
    ++image_requests_;
    const HttpResponse img = http_.get(c.thumb, "mapillary thumb");
    const std::string iwhat = "Mapillary image " + c.id;
    if (!img.ok()) {
      const FetchOutcome f = httpFailureOutcome(img, iwhat, opt_.token_env);
      if (f.status == FetchStatus::kDenied || f.status == FetchStatus::kOverQuota) return f;
      ++failed;
      failures += (failures.empty() ? "" : "; ") + f.message;
      continue;
    }
    int w = 0, h = 0;
    if (std::string why = checkFetchedJpeg(img.body, opt_.max_pixels, &w, &h); !why.empty()) {
      ++failed;
      failures += (failures.empty() ? "" : "; ") + iwhat + ": " + why;
      continue;
    }
    if (c.pano && w != 2 * h) {
      ++failed;
      failures += (failures.empty() ? "" : "; ") + iwhat + ": a 360 degree image that is not 2:1";
      continue;
    }
    StoredView v;
    v.lat_deg = c.lat;
    v.lon_deg = c.lon;
    v.heading_deg = c.heading;
    v.panorama = c.pano;
    if (!c.pano)
      v.fov_deg = c.fov < 0 ? -c.fov : 2.0 * std::atan(w / (2.0 * c.fov * std::max(w, h))) * 180.0 / M_PI;
    v.width = w;
    v.height = h;
    v.captured_at_ms = c.captured_at_ms;
    v.source = kSource;
    v.source_key = c.id;
    v.licence = opt_.licence;
    v.jpeg = img.body;
    if (store.insert(v) != 0)
      ++o.stored;
    else
      ++o.already;
  }
  if (o.stored > 0) {
    o.status = FetchStatus::kStored;
    o.message = std::to_string(o.stored) + " Mapillary images stored near " + where;
  } else if (failed > 0) {
    o.status = FetchStatus::kFailed;
    o.message = failures;
  } else if (o.already > 0) {
    o.status = FetchStatus::kAlready;
    o.message = "the Mapillary images near " + std::string(where) + " are stored already";
  } else {
    o.status = FetchStatus::kNoImagery;
    o.message =
        what + ": no image within " + std::to_string(std::lround(r)) + " m looking along the route" +
        (skipped_fov ? " (" + std::to_string(skipped_fov) + " without camera parameters skipped)" : "");
  }
  if (failed > 0 && o.stored > 0) o.message += " (" + std::to_string(failed) + " failed: " + failures + ")";
  o.message = http_.redact(o.message + paging_note);
  return o;
}

std::string urlOrigin(const std::string& url) {
  const std::size_t scheme = url.find("://");
  if (scheme == std::string::npos) return {};
  std::size_t end = url.find_first_of("/?#", scheme + 3);
  if (end == std::string::npos) end = url.size();
  std::string o = url.substr(0, end);
  // userinfo@ would let a link name any host after a harmless-looking prefix: compare what follows it
  if (const std::size_t at = o.find('@', scheme + 3); at != std::string::npos)
    o.erase(scheme + 3, at - scheme - 2);
  for (char& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return o;
}

}  // namespace sd
