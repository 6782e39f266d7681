#include "io/http_client.h"

#include <curl/curl.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <mutex>
#include <thread>

#include "core/time.h"
#include "core/trace.h"

namespace sd {

std::string HttpOptions::check() const {
  if (!(connect_timeout_s > 0)) return "connect_timeout_s must be > 0";
  if (!(total_timeout_s > 0)) return "total_timeout_s must be > 0";
  if (retries < 0 || retries > 20) return "retries must be in [0, 20]";
  if (!(backoff_s >= 0) || !(backoff_max_s >= backoff_s)) return "backoff_s must be in [0, backoff_max_s]";
  if (max_bytes < 1024) return "max_bytes must be >= 1024";
  return {};
}

std::string HttpRetryOptions::checkHttp(const std::string& base_url) const {
  if (base_url.rfind("http://", 0) != 0 && base_url.rfind("https://", 0) != 0)
    return "base_url must start with http:// or https://";
  return http().check();
}

HttpOptions HttpRetryOptions::http() const {
  HttpOptions h;
  static_cast<HttpRetryOptions&>(h) = *this;
  return h;
}

namespace {

void globalInit() {
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

struct Sink {
  std::string* body;
  std::int64_t max_bytes;
  bool too_large = false;
};

size_t onBody(char* data, size_t size, size_t n, void* user) {
  auto* s = static_cast<Sink*>(user);
  const size_t len = size * n;
  if (static_cast<std::int64_t>(s->body->size() + len) > s->max_bytes) {
    s->too_large = true;
    return 0;  // aborts the transfer (CURLE_WRITE_ERROR)
  }
  s->body->append(data, len);
  return len;
}

bool retryable(const HttpResponse& r) { return r.status == 0 || r.status == 429 || r.status >= 500; }

}  // namespace

HttpClient::HttpClient(HttpOptions options) : opt_(std::move(options)) {
  globalInit();
  curl_ = curl_easy_init();
  if (!curl_) throw std::runtime_error("libcurl: curl_easy_init failed");
}

HttpClient::~HttpClient() { curl_easy_cleanup(static_cast<CURL*>(curl_)); }

void HttpClient::addSecret(const std::string& secret) {
  if (secret.size() < 4) return;
  secrets_.push_back(secret);
  secrets_.push_back(escape(secret));  // as it appears in a query string
  // Longest first, so that a secret containing another is replaced whole.
  std::sort(secrets_.begin(), secrets_.end(),
            [](const auto& a, const auto& b) { return a.size() > b.size(); });
  secrets_.erase(std::unique(secrets_.begin(), secrets_.end()), secrets_.end());
}

std::string HttpClient::redact(const std::string& text) const {
  std::string out = text;
  for (const auto& s : secrets_) {
    for (std::size_t at = out.find(s); at != std::string::npos; at = out.find(s, at + 3))
      out.replace(at, s.size(), "***");
  }
  return out;
}

std::string HttpClient::escape(const std::string& value) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : value) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

HttpResponse HttpClient::once(const std::string& url, double* retry_after_s) {
  CURL* c = static_cast<CURL*>(curl_);
  curl_easy_reset(c);
  HttpResponse r;
  Sink sink{&r.body, opt_.max_bytes};
  char errbuf[CURL_ERROR_SIZE] = {0};
  curl_easy_setopt(c, CURLOPT_URL, url.c_str());
  curl_easy_setopt(c, CURLOPT_PROTOCOLS_STR, "http,https");
  curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);  // timeouts without SIGALRM (threads)
  curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT_MS, static_cast<long>(opt_.connect_timeout_s * 1000));
  curl_easy_setopt(c, CURLOPT_TIMEOUT_MS, static_cast<long>(opt_.total_timeout_s * 1000));
  curl_easy_setopt(c, CURLOPT_MAXFILESIZE_LARGE, static_cast<curl_off_t>(opt_.max_bytes));
  curl_easy_setopt(c, CURLOPT_FOLLOWLOCATION, 1L);  // Mapillary's thumbnails redirect to a CDN
  curl_easy_setopt(c, CURLOPT_MAXREDIRS, 5L);
  curl_easy_setopt(c, CURLOPT_USERAGENT, opt_.user_agent.c_str());
  curl_easy_setopt(c, CURLOPT_ERRORBUFFER, errbuf);
  curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, onBody);
  curl_easy_setopt(c, CURLOPT_WRITEDATA, &sink);
  ++requests_;
  const CURLcode rc = curl_easy_perform(c);
  if (rc != CURLE_OK) {
    if (sink.too_large || rc == CURLE_FILESIZE_EXCEEDED) {
      r.error = "response larger than " + std::to_string(opt_.max_bytes) + " bytes";
      r.status = -1;  // not retried
    } else {
      r.error = redact(errbuf[0] ? std::string(errbuf) : std::string(curl_easy_strerror(rc)));
      r.status = 0;
    }
    return r;
  }
  curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r.status);
  char* ct = nullptr;
  if (curl_easy_getinfo(c, CURLINFO_CONTENT_TYPE, &ct) == CURLE_OK && ct) r.content_type = ct;
  curl_off_t wait = -1;
  if (curl_easy_getinfo(c, CURLINFO_RETRY_AFTER, &wait) == CURLE_OK && wait > 0)
    *retry_after_s = static_cast<double>(wait);
  return r;
}

HttpResponse HttpClient::get(const std::string& url, const char* what) {
  TraceScope scope(what, "http");
  double backoff = opt_.backoff_s;
  HttpResponse r;
  for (int attempt = 0;; ++attempt) {
    double retry_after = -1;
    const int before = r.attempts;
    r = once(url, &retry_after);
    r.attempts = before + 1;
    if (r.status == -1) break;  // too large: retrying would fetch it again
    if (!retryable(r) || attempt >= opt_.retries) break;
    const double wait = std::min(opt_.backoff_max_s, std::max(backoff, retry_after));
    if (Trace::global().enabled())
      Trace::global().instant("http retry", "http",
                              {{"what", what}, {"status", r.status}, {"error", r.error}, {"wait_s", wait}});
    std::this_thread::sleep_for(std::chrono::duration<double>(wait));
    backoff = std::min(opt_.backoff_max_s, backoff * 2);
  }
  if (r.status == -1) r.status = 0;
  if (scope.active()) {
    scope.arg("url", redact(url));
    scope.arg("status", r.status);
    scope.arg("attempts", r.attempts);
    if (!r.error.empty()) scope.arg("error", r.error);
  }
  return r;
}

}  // namespace sd
