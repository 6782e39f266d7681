#pragma once
// A minimal HTTP/1.1 server on 127.0.0.1 for the provider tests: it binds a free port (port 0) and listens
// before the constructor returns, so a client can connect at once (no sleep, no readiness poll). One
// thread answers one request per connection (Connection: close) through the test's handler, and records
// every request target it received.
#include <atomic>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace sd::test {

struct HttpTestRequest {
  std::string target;                         ///< "/path?query" as received
  std::string path;                           ///< "/path"
  std::map<std::string, std::string> params;  ///< the query, percent-decoded
};

struct HttpTestReply {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  ///< extra headers ("Retry-After", "0")
  bool hang = false;  ///< send nothing until the client gives up (a timeout) or the server stops
};

class HttpTestServer {
 public:
  using Handler = std::function<HttpTestReply(const HttpTestRequest&)>;
  explicit HttpTestServer(Handler handler);
  ~HttpTestServer();
  HttpTestServer(const HttpTestServer&) = delete;
  HttpTestServer& operator=(const HttpTestServer&) = delete;

  int port() const { return port_; }
  /// "http://127.0.0.1:PORT"
  std::string base() const;
  /// Every request target received so far, in order.
  std::vector<std::string> targets() const;
  /// Requests whose path is `path`.
  int count(const std::string& path) const;

 private:
  void run();
  void serve(int fd);

  Handler handler_;
  int listen_fd_ = -1, port_ = 0;
  int stop_pipe_[2] = {-1, -1};
  std::thread thread_;
  mutable std::mutex mu_;
  std::vector<HttpTestRequest> requests_;
};

/// Percent-decoding of a query component ('+' is a space).
std::string percentDecode(const std::string& s);

}  // namespace sd::test
