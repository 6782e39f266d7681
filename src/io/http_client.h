#pragma once
// A small blocking HTTP GET client on libcurl for the imagery providers (io/streetview_provider.h,
// io/mapillary_provider.h): connect and total timeouts, a response size limit, retries with exponential
// backoff on 5xx, 429 and transport errors (a 429's Retry-After is honoured up to the backoff ceiling).
//
// Secrets: a provider registers the values that must never be shown (API key, signing secret, access
// token) with addSecret(); every message the client makes (errors, trace events, the URL it reports) has
// them replaced by "***", and redact() does the same for the provider's own messages. URLs given to get()
// carry the secret (the service needs it); only redacted forms ever leave this class.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace sd {

struct HttpOptions;

/// The timeouts and the retry schedule of a client. The imagery providers' options derive from it: their
/// config sections carry these keys under the same names (streetview.retries, mapillary.retries, ...), listed
/// in their visit() by visitHttp(), and http() makes their client's options.
struct HttpRetryOptions {
  double connect_timeout_s = 5.0;  ///< TCP (and TLS) connection set-up
  double total_timeout_s = 20.0;   ///< one attempt, from connecting to the last byte
  int retries = 3;                 ///< further attempts after a 5xx, a 429 or a transport error
  double backoff_s = 0.5;          ///< wait before the first retry; doubled each retry
  double backoff_max_s = 8.0;      ///< no wait longer than this (also caps a 429's Retry-After)

  template <class V>
  void visitHttp(V& v) {
    v("connect_timeout_s", connect_timeout_s);
    v("total_timeout_s", total_timeout_s);
    v("retries", retries);
    v("backoff_s", backoff_s);
    v("backoff_max_s", backoff_max_s);
  }
  /// What is wrong with a provider's base URL (http:// or https://) or these settings; empty when fine.
  std::string checkHttp(const std::string& base_url) const;
  /// A client's options with these settings (HttpOptions' defaults for the rest).
  HttpOptions http() const;
};

struct HttpOptions : HttpRetryOptions {
  std::int64_t max_bytes = 32 << 20;  ///< a larger response is abandoned (an error, not retried)
  std::string user_agent = "safedrive/0.1";

  std::string check() const;
};

struct HttpResponse {
  long status = 0;           ///< HTTP status of the last attempt (0: none, a transport error)
  std::string body;          ///< its body
  std::string content_type;  ///< its Content-Type header
  int attempts = 0;          ///< requests made (1 + retries used)
  std::string error;         ///< transport error of the last attempt ("" when a status came back), redacted
  bool ok() const { return error.empty() && status >= 200 && status < 300; }
};

class HttpClient {
 public:
  explicit HttpClient(HttpOptions options = {});
  ~HttpClient();
  HttpClient(const HttpClient&) = delete;
  HttpClient& operator=(const HttpClient&) = delete;

  /// A value that must never appear in anything this client reports (ignored when shorter than 4
  /// characters: replacing "a" everywhere would make messages unreadable, and no real secret is that short).
  void addSecret(const std::string& secret);
  /// `text` with every registered secret replaced by "***".
  std::string redact(const std::string& text) const;

  /// GET `url`, retrying as the options say. Never throws for HTTP or network failures: look at the
  /// response (status, error). `what` names the request in trace events ("gsv metadata").
  HttpResponse get(const std::string& url, const char* what = "http get");

  /// Requests made so far (every attempt), for tests and summaries.
  long long requests() const { return requests_; }
  const HttpOptions& options() const { return opt_; }

  /// Percent-encodes a query value (RFC 3986 unreserved characters stay).
  static std::string escape(const std::string& value);

 private:
  HttpResponse once(const std::string& url, double* retry_after_s);

  HttpOptions opt_;
  void* curl_ = nullptr;  // CURL*, reused across requests (keeps the connection alive)
  std::vector<std::string> secrets_;
  long long requests_ = 0;
};

}  // namespace sd
