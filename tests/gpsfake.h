#pragma once
// A real gpsd fed by gpsfake (Debian packages gpsd, gpsd-clients) for the tests of the live GPS path, and an
// NMEA log written at test time.
//
// gpsfake starts gpsd on 127.0.0.1:PORT (a free port) and replays the log into it through a pty. It runs in
// a process group of its own so that ending it (kill of that group) also ends its gpsd, which gpsfake leaves
// running when it is killed alone.
#include <doctest/doctest.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

extern char** environ;

namespace sd::test {

/// A TCP port on 127.0.0.1 that nothing listens on now (the kernel's choice for port 0).
inline int freeTcpPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  socklen_t len = sizeof a;
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0);
  ::close(fd);
  return ntohs(a.sin_port);
}

/// One epoch of an NMEA log: a fix (RMC status A, GGA quality 1) or none (RMC V, GGA 0, no position).
struct NmeaEpoch {
  int second = 0;  ///< seconds after 12:00:00 UTC, 2024-03-17
  bool fix = true;
  double lat_deg = 0, lon_deg = 0;
  double speed_knots = 0, course_deg = 0;
  double alt_m = 0;
};

inline std::string nmeaSentence(const std::string& body) {
  unsigned char c = 0;
  for (char ch : body) c ^= static_cast<unsigned char>(ch);
  char tail[8];
  std::snprintf(tail, sizeof tail, "*%02X\r\n", c);
  return "$" + body + tail;
}

inline std::string nmeaLatLon(double lat, double lon) {
  const double alat = std::abs(lat), alon = std::abs(lon);
  const int dlat = static_cast<int>(alat), dlon = static_cast<int>(alon);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%02d%07.4f,%c,%03d%07.4f,%c", dlat, (alat - dlat) * 60,
                lat >= 0 ? 'N' : 'S', dlon, (alon - dlon) * 60, lon >= 0 ? 'E' : 'W');
  return buf;
}

/// RMC and GGA per epoch (GP talker), one epoch per second of UTC time.
inline std::string nmeaLog(const std::vector<NmeaEpoch>& epochs) {
  std::string out;
  for (const NmeaEpoch& e : epochs) {
    char t[32];
    std::snprintf(t, sizeof t, "%02d%02d%02d.00", 12 + e.second / 3600, (e.second / 60) % 60, e.second % 60);
    char rest[128];
    if (e.fix) {
      std::snprintf(rest, sizeof rest, ",%.1f,%.1f,170324,,,A", e.speed_knots, e.course_deg);
      out += nmeaSentence("GPRMC," + std::string(t) + ",A," + nmeaLatLon(e.lat_deg, e.lon_deg) + rest);
      std::snprintf(rest, sizeof rest, ",1,08,0.9,%.1f,M,0.0,M,,", e.alt_m);
      out += nmeaSentence("GPGGA," + std::string(t) + "," + nmeaLatLon(e.lat_deg, e.lon_deg) + rest);
    } else {
      out += nmeaSentence("GPRMC," + std::string(t) + ",V,,,,,,,170324,,,N");
      out += nmeaSentence("GPGGA," + std::string(t) + ",,,,,0,00,99.9,,M,,M,,");
    }
  }
  return out;
}

/// UTC Unix seconds of an epoch (2024-03-17T12:00:00Z + second).
inline double nmeaEpochUtc(const NmeaEpoch& e) { return 1710676800.0 + e.second; }

/// A drive east along a parallel at `speed_knots`: `n` epochs from `first_second`, all with a fix.
inline std::vector<NmeaEpoch> nmeaDrive(int first_second, int n, double lat0, double lon0,
                                        double speed_knots = 20) {
  std::vector<NmeaEpoch> v;
  const double mps = speed_knots * 1852.0 / 3600.0;
  for (int i = 0; i < n; ++i) {
    NmeaEpoch e;
    e.second = first_second + i;
    e.lat_deg = lat0;
    // metres east to degrees of longitude on this parallel, rounded to what the NMEA text carries
    const double lon = lon0 + i * mps / (111319.49 * std::cos(lat0 * M_PI / 180));
    e.lon_deg = std::round(lon * 600000) / 600000;
    e.lat_deg = std::round(lat0 * 600000) / 600000;
    e.speed_knots = speed_knots;
    e.course_deg = 90;
    e.alt_m = 12.5;
    v.push_back(e);
  }
  return v;
}

/// gpsfake on 127.0.0.1:port replaying `log` once, `cycle_s` seconds between sentences; gpsd reads the pty
/// from the start (-n), not only once a client watches.
class GpsFake {
 public:
  GpsFake(const std::filesystem::path& log, int port, double cycle_s, const std::filesystem::path& out)
      : out_(out) {
    char cycle[32];
    std::snprintf(cycle, sizeof cycle, "%.3f", cycle_s);
    // -n: gpsd reads the pty from the start, not only once a client watches. Without it, a client that
    // watched before gpsfake had added the pty, or came back after its silence watchdog, got nothing for
    // a whole run on a loaded CI machine (6 connections, no report in 30 s).
    std::vector<std::string> args = {"gpsfake", "-1",  "-n",        "-q", "-P", std::to_string(port),
                                     "-c",      cycle, log.string()};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawnattr_t at;
    posix_spawnattr_init(&at);
    posix_spawnattr_setflags(&at, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&at, 0);  // its own group: gpsd goes with it
    const int rc = posix_spawnp(&pid_, "gpsfake", &fa, &at, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&at);
    REQUIRE_MESSAGE(rc == 0, "cannot start gpsfake (Debian package gpsd-clients): " << std::strerror(rc));
  }
  ~GpsFake() { kill(); }
  GpsFake(const GpsFake&) = delete;
  GpsFake& operator=(const GpsFake&) = delete;

  /// Ends gpsfake and its gpsd (SIGTERM to the group, SIGKILL if still there after 3 s) and reaps it.
  void kill() {
    if (pid_ <= 0) return;
    ::kill(-pid_, SIGTERM);
    // wait for its exit on a pidfd (readable once the process has ended), 3 s at most
    const int pfd = static_cast<int>(::syscall(SYS_pidfd_open, pid_, 0));
    if (pfd >= 0) {
      pollfd p{pfd, POLLIN, 0};
      if (::poll(&p, 1, 3000) <= 0) ::kill(-pid_, SIGKILL);
      ::close(pfd);
    } else {
      ::kill(-pid_, SIGKILL);
    }
    int status = 0;
    ::waitpid(pid_, &status, 0);
    ::kill(-pid_, SIGKILL);  // gpsd, which outlives gpsfake
    pid_ = -1;
  }
  std::string output() const {
    std::ifstream in(out_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  std::filesystem::path out_;
  pid_t pid_ = -1;
};

}  // namespace sd::test
