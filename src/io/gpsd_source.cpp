#include "io/gpsd_source.h"

#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "io/poses/gpsd_json.h"

namespace sd {

std::string GpsdSourceOptions::check() const {
  if (host.empty()) return "host: empty";
  if (port <= 0 || port > 65535) return "port: " + std::to_string(port) + " is not in [1, 65535]";
  if (!(connect_timeout_s > 0)) return "connect_timeout_s: must be positive";
  if (!(reconnect_min_s > 0)) return "reconnect_min_s: must be positive";
  if (reconnect_max_s < reconnect_min_s) return "reconnect_max_s: less than reconnect_min_s";
  if (!(silence_timeout_s > 0)) return "silence_timeout_s: must be positive";
  if (max_queued == 0) return "max_queued: must be positive";
  return {};
}

GpsdSourceOptions parseGpsdUrl(const std::string& url) {
  std::string rest = url;
  const std::string scheme = "gpsd://";
  if (rest.rfind(scheme, 0) == 0) rest = rest.substr(scheme.size());
  while (!rest.empty() && rest.back() == '/') rest.pop_back();
  GpsdSourceOptions o;
  const auto colon = rest.rfind(':');
  if (colon == std::string::npos) {
    o.host = rest;
  } else {
    o.host = rest.substr(0, colon);
    const std::string p = rest.substr(colon + 1);
    char* end = nullptr;
    const long v = std::strtol(p.c_str(), &end, 10);
    if (p.empty() || *end != '\0' || v <= 0 || v > 65535)
      throw std::invalid_argument("'" + url + "': the port '" + p + "' is not a number in [1, 65535]");
    o.port = static_cast<int>(v);
  }
  if (o.host.empty()) throw std::invalid_argument("'" + url + "': no host (expected gpsd://HOST:PORT)");
  return o;
}

GpsdSource::GpsdSource(GpsdSourceOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("gpsd source: " + err);
  if (pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0)
    throw std::runtime_error(std::string("gpsd source: pipe: ") + std::strerror(errno));
  thread_ = std::thread([this] { run(); });
}

GpsdSource::~GpsdSource() {
  stop();
  if (wake_[0] >= 0) close(wake_[0]);
  if (wake_[1] >= 0) close(wake_[1]);
}

void GpsdSource::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (wake_[1] >= 0) {
    const char c = 1;
    [[maybe_unused]] const ssize_t n = write(wake_[1], &c, 1);
  }
  if (thread_.joinable()) thread_.join();
}

std::string GpsdSource::describe() const { return "gpsd " + opt_.host + ":" + std::to_string(opt_.port); }

std::optional<GpsdEvent> GpsdSource::next(double timeout_s) {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return !queue_.empty() || stopping_; });
  if (queue_.empty()) return std::nullopt;
  GpsdEvent e = std::move(queue_.front());
  queue_.pop_front();
  return e;
}

std::vector<GpsdEvent> GpsdSource::drain() {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<GpsdEvent> out(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
  queue_.clear();
  return out;
}

GpsdStatus GpsdSource::status() const {
  std::lock_guard<std::mutex> lock(mu_);
  return status_;
}

void GpsdSource::push(GpsdEvent e) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (queue_.size() >= opt_.max_queued) {
      queue_.pop_front();
      ++status_.dropped_events;
    }
    queue_.push_back(std::move(e));
  }
  cv_.notify_all();
}

bool GpsdSource::waitStop(double seconds) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, std::chrono::duration<double>(seconds), [&] { return stopping_; });
}

namespace {

std::string errnoText(const std::string& what) { return what + ": " + std::strerror(errno); }

/// A TCP connection to host:port within timeout_s, or -1 with `why` set.
int connectTo(const std::string& host, int port, double timeout_s, int wake_fd, std::string& why) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const int gai = getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res);
  if (gai != 0) {
    why = "cannot resolve '" + host + "': " + gai_strerror(gai);
    return -1;
  }
  int fd = -1;
  for (addrinfo* a = res; a; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) {
      why = errnoText("socket");
      continue;
    }
    int rc = connect(fd, a->ai_addr, a->ai_addrlen);
    if (rc != 0 && errno == EINPROGRESS) {
      pollfd p[2] = {{fd, POLLOUT, 0}, {wake_fd, POLLIN, 0}};
      rc = poll(p, 2, static_cast<int>(timeout_s * 1000));
      if (rc == 0) {
        why = "connection timed out";
        rc = -1;
      } else if (rc > 0 && (p[1].revents & POLLIN)) {
        why = "stopped";
        rc = -1;
      } else if (rc > 0) {
        int err = 0;
        socklen_t len = sizeof err;
        getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
        if (err != 0) {
          why = std::string("connect: ") + std::strerror(err);
          rc = -1;
        } else {
          rc = 0;
        }
      } else {
        why = errnoText("poll");
      }
    } else if (rc != 0) {
      why = errnoText("connect");
    }
    if (rc == 0) break;
    close(fd);
    fd = -1;
  }
  freeaddrinfo(res);
  return fd;
}

bool writeAll(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      pollfd p{fd, POLLOUT, 0};
      if (poll(&p, 1, 1000) <= 0) return false;
      continue;
    }
    if (n <= 0) return false;
    off += static_cast<std::size_t>(n);
  }
  return true;
}

}  // namespace

void GpsdSource::run() {
  double backoff = opt_.reconnect_min_s;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stopping_) return;
    }
    std::string why;
    const int fd = connectTo(opt_.host, opt_.port, opt_.connect_timeout_s, wake_[0], why);
    if (fd < 0) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        ++status_.failed_attempts;
        status_.last_error = describe() + ": " + why;
      }
      if (waitStop(backoff)) return;
      backoff = std::min(backoff * 2, opt_.reconnect_max_s);
      continue;
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      status_.connected = true;
      ++status_.connects;
    }
    GpsdEvent up;
    up.kind = GpsdEventKind::kConnected;
    up.t_received_ns = steadyNowNs();
    up.detail = describe();
    push(std::move(up));
    session(fd, why);
    close(fd);
    {
      std::lock_guard<std::mutex> lock(mu_);
      status_.connected = false;
      status_.last_error = describe() + ": " + why;
      if (stopping_) return;
    }
    GpsdEvent down;
    down.kind = GpsdEventKind::kDisconnected;
    down.t_received_ns = steadyNowNs();
    down.detail = why;
    push(std::move(down));
    backoff = opt_.reconnect_min_s;  // it was up: try again soon, then back off
    if (waitStop(backoff)) return;
  }
}

void GpsdSource::session(int fd, std::string& why) {
  if (!writeAll(fd, "?WATCH={\"enable\":true,\"json\":true};\n")) {
    why = errnoText("sending WATCH");
    return;
  }
  std::string buf;
  char chunk[4096];
  Nanos last_data = steadyNowNs();
  for (;;) {
    pollfd p[2] = {{fd, POLLIN, 0}, {wake_[0], POLLIN, 0}};
    const int rc = poll(p, 2, 250);
    if (rc < 0 && errno == EINTR) continue;
    if (rc < 0) {
      why = errnoText("poll");
      return;
    }
    if (p[1].revents & POLLIN) {
      why = "stopped";
      return;
    }
    if (rc == 0 || !(p[0].revents & (POLLIN | POLLHUP | POLLERR))) {
      if (nsToS(steadyNowNs() - last_data) > opt_.silence_timeout_s) {
        why = "no data for " + std::to_string(opt_.silence_timeout_s) + " s";
        return;
      }
      continue;
    }
    const ssize_t n = recv(fd, chunk, sizeof chunk, 0);
    if (n < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) continue;
    if (n < 0) {
      why = errnoText("recv");
      return;
    }
    if (n == 0) {
      why = "gpsd closed the connection";
      return;
    }
    last_data = steadyNowNs();
    buf.append(chunk, static_cast<std::size_t>(n));
    std::size_t start = 0;
    for (std::size_t nl; (nl = buf.find('\n', start)) != std::string::npos; start = nl + 1) {
      std::string line = buf.substr(start, nl - start);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (!line.empty()) handleLine(line);
    }
    buf.erase(0, start);
    if (buf.size() > (1u << 20)) {  // gpsd's reports are far shorter: not gpsd, or garbage
      why = "a line longer than 1 MiB (is this gpsd?)";
      return;
    }
  }
}

void GpsdSource::handleLine(const std::string& line) {
  const Nanos now = steadyNowNs();
  std::string field;
  std::optional<GpsdFix> fix;
  try {
    fix = gpsdTpvToSample(line, &field);
  } catch (const std::runtime_error& e) {
    std::lock_guard<std::mutex> lock(mu_);
    ++status_.bad_lines;
    status_.last_error = describe() + " (" + field + "): " + e.what();
    return;
  }
  if (!fix) return;  // not a TPV (VERSION, DEVICES, WATCH, SKY, ...)
  GpsdEvent e;
  e.t_received_ns = now;
  e.json = line;
  e.mode = fix->mode;
  if (fix->mode < 2) {
    e.kind = GpsdEventKind::kNoFix;
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++status_.no_fix;
      if (!status_.in_no_fix) ++status_.no_fix_periods;
      status_.in_no_fix = true;
    }
    push(std::move(e));
    return;
  }
  e.kind = GpsdEventKind::kFix;
  e.sample = fix->sample;
  if (!e.sample.accuracy_m) {  // no epx/epy (no GST sentence): gpsd's horizontal estimate from HDOP
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    const auto it = j.find("eph");
    if (it != j.end() && it->is_number() && std::isfinite(it->get<double>()) && it->get<double>() >= 0)
      e.sample.accuracy_m = it->get<double>();
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++status_.fixes;
    status_.in_no_fix = false;
    e.same_epoch = last_fix_t_ && *last_fix_t_ == e.sample.t_s;
  }
  last_fix_t_ = e.sample.t_s;
  push(std::move(e));
}

void GpsdClockMap::observe(double fix_utc_s, Nanos received_steady_ns) {
  const Nanos off = received_steady_ns - sToNs(fix_utc_s);
  if (!offset_ns_ || off < *offset_ns_) offset_ns_ = off;
}

Nanos GpsdClockMap::toSteadyNs(double fix_utc_s) const { return sToNs(fix_utc_s) + offset_ns_.value_or(0); }

}  // namespace sd
