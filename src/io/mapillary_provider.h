#pragma once
// Mapillary API v4 as an imagery provider (formats: ../shared/reference/formats.md). It only fills an
// imagery store: for a route point, one image search in the box of search_radius_m around it
// (BASE/images?access_token=T&bbox=minLon,minLat,maxLon,maxLat&fields=id,computed_geometry,
// computed_compass_angle,captured_at,thumb_1024_url,is_pano,camera_parameters&limit=N), then the thumbnails
// of the nearest images within search_radius_m that look within max_heading_diff_deg of the route (panoramas
// at any heading), the max_per_point nearest (those stored already count: a point is fetched once). The image
// bytes are stored (the thumbnail URLs expire), with the computed position and compass angle, the capture
// time, source "mapillary", source_key = the image id (so each image is fetched once) and the licence. The
// fov of a perspective image comes from its camera_parameters (focal length relative to the larger side); an
// image without them is skipped unless default_fov_deg > 0. A panorama must be 2:1 (equirectangular).
//
// A search answer with more results carries a link to the next page ("paging": {"next": URL}, the Graph
// API's cursor paging): it is followed, up to max_pages pages, and only when it stays on base_url's scheme,
// host and port (the token travels with it; a link elsewhere is not followed and the message says so). A next
// link without the token gets it added; a link seen before ends the walk. A later page that fails ends the
// walk with what the earlier pages gave (a refused token or the quota still ends the point).
//
// The access token comes from the environment variable named by token_env; it is never printed, traced,
// logged, written into a file or made part of a cache key (HttpClient::redact). 401/403 -> kDenied, 429
// after retries -> kOverQuota, others as for Street View. Not thread-safe (one connection).
#include <string>

#include "io/http_client.h"
#include "io/imagery_provider.h"

namespace sd {

/// With the HTTP settings of HttpRetryOptions (connect_timeout_s, total_timeout_s, retries, backoff_s,
/// backoff_max_s).
struct MapillaryOptions : HttpRetryOptions {
  std::string base_url = "https://graph.mapillary.com";  ///< Graph API root (images search is BASE/images)
  std::string token_env = "SAFEDRIVE_MAPILLARY_TOKEN";   ///< environment variable holding the access token
  double search_radius_m = 25;       ///< images farther than this from the route point are not fetched
  double max_heading_diff_deg = 60;  ///< perspective images must look within this of the route's heading
  int max_per_point = 2;             ///< new images fetched per route point (nearest first)
  int limit = 200;                   ///< search results asked for (the API allows up to 2000)
  int max_pages = 5;                 ///< search pages followed through paging.next (1: the first only)
  bool panoramas = true;             ///< fetch 360 degree images too
  double default_fov_deg = 0;        ///< fov of images without camera_parameters (0: skip them)
  double max_pixels = 4'194'304;     ///< a JPEG whose header claims more pixels is refused undecoded
  std::string licence = "CC BY-SA 4.0, Mapillary";  ///< licence of the stored images

  template <class V>
  void visit(V& v) {
    v("base_url", base_url);
    v("token_env", token_env);
    v("search_radius_m", search_radius_m);
    v("max_heading_diff_deg", max_heading_diff_deg);
    v("max_per_point", max_per_point);
    v("limit", limit);
    v("max_pages", max_pages);
    v("panoramas", panoramas);
    v("default_fov_deg", default_fov_deg);
    v("max_pixels", max_pixels);
    visitHttp(v);
    v("licence", licence);
  }
  std::string check() const;
};

class MapillaryProvider : public ImageryProvider {
 public:
  static constexpr const char* kSource = "mapillary";
  /// Reads the token from the environment; throws std::runtime_error naming the variable (never its value)
  /// when it is missing, or for options that check() rejects.
  explicit MapillaryProvider(MapillaryOptions options = {});

  FetchOutcome fetchInto(const ProviderRequest& req, ImageryStore& store) override;
  std::string source() const override { return kSource; }
  long long requests() const override { return http_.requests(); }
  std::string describe() const override { return "Mapillary (" + http_.redact(opt_.base_url) + ")"; }
  long long imageRequests() const { return image_requests_; }
  /// Search pages requested so far (the first page of each point and every next page followed).
  long long searchPages() const { return search_pages_; }

 private:
  MapillaryOptions opt_;
  std::string token_;
  HttpClient http_;
  long long image_requests_ = 0;
  long long search_pages_ = 0;
};

/// "scheme://host[:port]" of a URL, lower-cased scheme and host ("" when it has no "://").
std::string urlOrigin(const std::string& url);

}  // namespace sd
