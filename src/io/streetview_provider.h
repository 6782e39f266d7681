#pragma once
// Google Street View Static API as an imagery provider (formats: ../shared/reference/formats.md). It only
// fills an imagery store: a request first asks the free metadata endpoint which panorama is near
// (BASE/metadata?location=LAT,LON&radius=R&source=outdoor), then, unless that panorama is stored at these
// angles already (source "gsv", source_key "PANO_ID h=H p=P f=F WxH": de-duplicated by pano_id), fetches the
// image (BASE?size=WxH&pano=ID&heading=H&pitch=P&fov=F&return_error_code=true): the live camera's fov
// (clamped to the API's 10..120) and aspect at most 640 pixels per side, the heading snapped to
// heading_step_deg so that nearby route points looking the same way share one view. The stored view has the
// panorama's position, the metadata's date (captured_at_ms, the first of the month) and copyright (licence).
//
// The API key comes from the environment variable named by key_env and the optional URL signing secret from
// secret_env (Google's scheme: HMAC-SHA1 of "PATH?QUERY" keyed with the URL-safe-base64-decoded secret,
// appended as &signature=URL-safe base64). Neither is ever printed, traced, logged, written into a file or
// made part of a cache key: every message goes through HttpClient::redact().
//
// Status handling: ZERO_RESULTS / NOT_FOUND (or a 404 image) -> kNoImagery; REQUEST_DENIED (or 401/403) ->
// kDenied; OVER_QUERY_LIMIT (or 429 after the client's retries) is retried with backoff, then kOverQuota;
// INVALID_REQUEST, UNKNOWN_ERROR, 5xx after retries, a timeout, a truncated JPEG or one whose header claims
// more than max_pixels (refused before decoding) -> kFailed. Not thread-safe (one connection).
#include <memory>
#include <string>

#include "io/http_client.h"
#include "io/imagery_provider.h"

namespace sd {

/// With the HTTP settings of HttpRetryOptions (connect_timeout_s, total_timeout_s, retries, backoff_s,
/// backoff_max_s).
struct StreetViewOptions : HttpRetryOptions {
  std::string base_url = "https://maps.googleapis.com/maps/api/streetview";  ///< image endpoint; metadata
                                                                             ///< is BASE/metadata
  std::string key_env = "SAFEDRIVE_GSV_KEY";        ///< environment variable holding the API key
  std::string secret_env = "SAFEDRIVE_GSV_SECRET";  ///< environment variable of the signing secret (optional)
  double radius_m = 50;                             ///< metadata search radius around the route point
  bool outdoor_only = true;                         ///< source=outdoor (no indoor panoramas)
  int max_side_px = 640;                            ///< the API's limit per side
  double heading_step_deg = 5;     ///< requested headings snap to multiples of this (0: exact)
  double max_pixels = 4'194'304;   ///< a JPEG whose header claims more pixels is refused undecoded
  std::string licence = "Google";  ///< licence when the metadata gives no copyright

  template <class V>
  void visit(V& v) {
    v("base_url", base_url);
    v("key_env", key_env);
    v("secret_env", secret_env);
    v("radius_m", radius_m);
    v("outdoor_only", outdoor_only);
    v("max_side_px", max_side_px);
    v("heading_step_deg", heading_step_deg);
    v("max_pixels", max_pixels);
    visitHttp(v);
    v("licence", licence);
  }
  std::string check() const;
};

/// Google's URL signature of "PATH?QUERY" (the URL without scheme and host) with a URL-safe base64 secret:
/// URL-safe base64 of HMAC-SHA1. Throws std::runtime_error (without the secret) when it does not decode.
std::string signGoogleUrl(const std::string& path_and_query, const std::string& secret_b64);
/// URL-safe base64 (with '=' padding) and its inverse (accepts the standard alphabet too; throws on bad
/// input).
std::string base64UrlEncode(const std::string& bytes);
std::string base64UrlDecode(const std::string& text);

class StreetViewProvider : public ImageryProvider {
 public:
  static constexpr const char* kSource = "gsv";
  /// Reads the key (and secret) from the environment; throws std::runtime_error naming the variable (never
  /// its value) when the key is missing, or for options that check() rejects.
  explicit StreetViewProvider(StreetViewOptions options = {});

  FetchOutcome fetchInto(const ProviderRequest& req, ImageryStore& store) override;
  std::string source() const override { return kSource; }
  long long requests() const override { return http_.requests(); }
  std::string describe() const override { return "Street View (" + http_.redact(opt_.base_url) + ")"; }
  long long imageRequests() const { return image_requests_; }

  /// The request URL (key and signature included) for an endpoint ("" = image, "/metadata") and query.
  std::string url(const std::string& endpoint, const std::string& query) const;
  /// The same URL as it may be shown: the key replaced by "***" (a signature reveals nothing of the secret).
  std::string shown(const std::string& url) const { return http_.redact(url); }

 private:
  struct Metadata;
  FetchOutcome metadata(const ProviderRequest& req, Metadata* m);

  StreetViewOptions opt_;
  std::string key_, secret_;
  HttpClient http_;
  long long image_requests_ = 0;
};

}  // namespace sd
