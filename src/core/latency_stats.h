#pragma once
// Per-stage latency statistics (count, mean, p50/p95/p99, max) and drop counters by reason, for the table at
// the end of a run and the summary.json. Thread-safe; every sample is kept (8 bytes each), so percentiles are
// exact: nearest rank, the p-th percentile is the smallest sample with at least p % of the samples <= it.
#include <cstdint>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/time.h"

namespace sd {

struct StageLatency {
  std::string stage;
  std::uint64_t count = 0;
  double mean_ms = 0, p50_ms = 0, p95_ms = 0, p99_ms = 0, max_ms = 0;
};

class LatencyStats {
 public:
  /// One duration of a stage, in milliseconds. Stages are listed in the order they first recorded.
  void record(std::string_view stage, double ms);
  void recordNs(std::string_view stage, Nanos ns) { record(stage, nsToMs(ns)); }
  /// Counts n drops for a reason ("stale", "no_pose_gap", "gate_full", ...).
  void drop(std::string_view reason, std::uint64_t n = 1);

  std::vector<StageLatency> summary() const;
  std::map<std::string, std::uint64_t> drops() const;
  std::uint64_t dropCount(std::string_view reason) const;

  /// A fixed-width text table of summary() and drops() for the end of a run.
  std::string table() const;
  /// {"stages": {"<stage>": {"count":..,"mean_ms":..,"p50_ms":..,"p95_ms":..,"p99_ms":..,"max_ms":..}, ...},
  ///  "drops": {"<reason>": n, ...}}
  nlohmann::json json() const;
  void clear();

  /// Nearest-rank percentile of unsorted values (p in [0, 100]); 0 for none.
  static double percentile(std::vector<double> values, double p);

 private:
  mutable std::mutex mu_;
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>, std::less<>> samples_;
  std::map<std::string, std::uint64_t, std::less<>> drops_;
};

/// Records the time from construction to destruction as one sample of a stage.
class ScopedLatency {
 public:
  ScopedLatency(LatencyStats& stats, const char* stage)
      : stats_(stats), stage_(stage), begin_(steadyNowNs()) {}
  ~ScopedLatency() { stats_.recordNs(stage_, steadyNowNs() - begin_); }
  ScopedLatency(const ScopedLatency&) = delete;
  ScopedLatency& operator=(const ScopedLatency&) = delete;

 private:
  LatencyStats& stats_;
  const char* stage_;
  Nanos begin_;
};

}  // namespace sd
