#pragma once
// Per-stage latency statistics (count, mean, p50/p95/p99, max) and drop counters by reason, for the table at
// the end of a run and the summary.json. Thread-safe, and bounded in memory however long the run:
// - count, mean, min and max are exact;
// - percentiles are nearest rank (the p-th percentile is the smallest sample with at least p % of the
//   samples <= it): exact for the first LatencyHistogram::kExactCap samples of a stage, then read from a
//   log-bucket histogram whose answer is within kRelativeError (0.5 %) of the exact one for samples in
//   [kMinMs, kMaxMs], within kMinMs/2 (0.5 us) below, and clamped to [min, max] (so p0 and p100 stay exact).
// A stage costs at most kExactCap * 8 bytes (32 KiB) before the switch and about 20 KiB after it.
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

/// One stage's samples in bounded memory (not thread-safe: LatencyStats locks around it).
class LatencyHistogram {
 public:
  static constexpr std::size_t kExactCap = 4096;   ///< samples kept exactly before the histogram takes over
  static constexpr double kRelativeError = 0.005;  ///< percentile accuracy of the histogram, relative
  static constexpr double kMinMs = 1e-3;           ///< below: one bucket (absolute error <= kMinMs / 2)
  static constexpr double kMaxMs = 1e8;            ///< above (27 h): the last bucket, clamped to the max

  void add(double ms);
  std::uint64_t count() const { return n_; }
  double mean() const { return n_ ? sum_ / static_cast<double>(n_) : 0.0; }
  double max() const { return n_ ? max_ : 0.0; }
  double min() const { return n_ ? min_ : 0.0; }
  /// Nearest-rank percentile, p in [0, 100]; 0 when empty.
  double percentile(double p) const;
  /// True once the samples no longer fit kExactCap and percentiles come from the histogram.
  bool approximate() const { return !buckets_.empty(); }
  /// Heap bytes held (the exact samples or the buckets).
  std::size_t memoryBytes() const;

  static std::size_t bucketCount();
  static std::size_t bucketOf(double ms);
  /// The value reported for a bucket: within kRelativeError of every value the bucket holds.
  static double representative(std::size_t bucket);

 private:
  std::vector<double> exact_;
  std::vector<std::uint64_t> buckets_;
  std::uint64_t n_ = 0;
  double sum_ = 0, min_ = 0, max_ = 0;
};

class LatencyStats {
 public:
  /// A handle of a stage or a drop reason: hot paths name it once and then count by handle, with no string
  /// compare per frame.
  using Key = std::uint32_t;
  /// The handle of a stage (registered on first use; stages are listed in the order they were registered).
  Key stageKey(std::string_view stage);
  /// The handle of a drop reason (registered on first use; reasons never dropped are not listed).
  Key dropKey(std::string_view reason);

  /// One duration of a stage, in milliseconds.
  void record(std::string_view stage, double ms);
  void record(Key stage, double ms);
  void recordNs(std::string_view stage, Nanos ns) { record(stage, nsToMs(ns)); }
  /// Counts n drops for a reason ("stale", "no_pose_gap", "gate_full", ...).
  void drop(std::string_view reason, std::uint64_t n = 1);
  void drop(Key reason, std::uint64_t n = 1);

  std::vector<StageLatency> summary() const;
  std::map<std::string, std::uint64_t> drops() const;
  std::uint64_t dropCount(std::string_view reason) const;

  /// A fixed-width text table of summary() and drops() for the end of a run.
  std::string table() const;
  /// {"stages": {"<stage>": {"count":..,"mean_ms":..,"p50_ms":..,"p95_ms":..,"p99_ms":..,"max_ms":..}, ...},
  ///  "drops": {"<reason>": n, ...}}
  nlohmann::json json() const;
  void clear();
  /// Heap bytes held by the samples of every stage (bounded: see the header comment).
  std::size_t memoryBytes() const;

  /// Nearest-rank percentile of unsorted values (p in [0, 100]); 0 for none.
  static double percentile(std::vector<double> values, double p);

 private:
  Key stageKeyLocked(std::string_view stage);
  Key dropKeyLocked(std::string_view reason);
  mutable std::mutex mu_;
  std::vector<std::string> stage_names_;
  std::vector<LatencyHistogram> stages_;
  std::map<std::string, Key, std::less<>> stage_index_;
  std::vector<std::string> drop_names_;
  std::vector<std::uint64_t> drops_;
  std::map<std::string, Key, std::less<>> drop_index_;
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
