#pragma once
// Time stamps: signed 64-bit nanoseconds, on the steady clock (latency) or the UTC clock (logs).
#include <chrono>
#include <cstdint>
#include <string>

namespace sd {

using Nanos = std::int64_t;

inline Nanos steadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
inline Nanos utcNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
inline double nsToMs(Nanos ns) { return static_cast<double>(ns) * 1e-6; }
inline double nsToS(Nanos ns) { return static_cast<double>(ns) * 1e-9; }
inline Nanos sToNs(double s) { return static_cast<Nanos>(s * 1e9 + (s >= 0 ? 0.5 : -0.5)); }
inline Nanos msToNs(double ms) { return sToNs(ms * 1e-3); }

/// Elapsed wall time on the steady clock, for per-step timings.
class Stopwatch {
 public:
  Stopwatch() : start_(steadyNowNs()) {}
  double ms() const { return nsToMs(steadyNowNs() - start_); }
  void reset() { start_ = steadyNowNs(); }

 private:
  Nanos start_;
};

/// ISO 8601 UTC text ("2026-12-12T11:04:02.123456789Z") for a UTC time stamp.
std::string formatUtcIso(Nanos utc_ns);

}  // namespace sd
