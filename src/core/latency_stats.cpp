#include "core/latency_stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace sd {

namespace {

// Bucket i >= 1 holds [kMinMs * g^(i-1), kMinMs * g^i) with g = (1 + a) / (1 - a): its representative
// kMinMs * g^(i-1) * 2g / (g + 1) is within a (relative) of both ends, so of every value inside.
const double kGamma = (1 + LatencyHistogram::kRelativeError) / (1 - LatencyHistogram::kRelativeError);
const double kLogGamma = std::log(kGamma);

}  // namespace

std::size_t LatencyHistogram::bucketCount() {
  static const auto n =
      static_cast<std::size_t>(std::ceil(std::log(kMaxMs / kMinMs) / kLogGamma)) + 2;  // + under, overflow
  return n;
}

std::size_t LatencyHistogram::bucketOf(double ms) {
  if (!(ms >= kMinMs)) return 0;  // also NaN
  const double i = std::floor(std::log(ms / kMinMs) / kLogGamma) + 1;
  return std::min(static_cast<std::size_t>(std::min(i, 1e9)), bucketCount() - 1);
}

double LatencyHistogram::representative(std::size_t bucket) {
  if (bucket == 0) return kMinMs / 2;
  return kMinMs * std::exp(static_cast<double>(bucket - 1) * kLogGamma) * 2 * kGamma / (kGamma + 1);
}

void LatencyHistogram::add(double ms) {
  if (n_ == 0) {
    min_ = max_ = ms;
  } else {
    min_ = std::min(min_, ms);
    max_ = std::max(max_, ms);
  }
  ++n_;
  sum_ += ms;
  if (buckets_.empty() && exact_.size() < kExactCap) {
    exact_.push_back(ms);
    return;
  }
  if (buckets_.empty()) {  // the switch: the exact samples move into the histogram and are freed
    buckets_.assign(bucketCount(), 0);
    for (double x : exact_) ++buckets_[bucketOf(x)];
    std::vector<double>().swap(exact_);
  }
  ++buckets_[bucketOf(ms)];
}

double LatencyHistogram::percentile(double p) const {
  if (n_ == 0) return 0.0;
  if (buckets_.empty()) return LatencyStats::percentile(exact_, p);
  const double rank = std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(n_));
  const auto k = static_cast<std::uint64_t>(std::max(rank, 1.0));
  if (k >= n_) return max_;
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < buckets_.size(); ++i) {
    seen += buckets_[i];
    if (seen >= k) return std::clamp(representative(i), min_, max_);
  }
  return max_;
}

std::size_t LatencyHistogram::memoryBytes() const {
  return exact_.capacity() * sizeof(double) + buckets_.capacity() * sizeof(std::uint64_t);
}

double LatencyStats::percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  const double rank = std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(v.size()));
  const auto k = std::min(static_cast<std::size_t>(std::max(rank, 1.0)) - 1, v.size() - 1);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

LatencyStats::Key LatencyStats::stageKeyLocked(std::string_view stage) {
  auto it = stage_index_.find(stage);
  if (it != stage_index_.end()) return it->second;
  const auto k = static_cast<Key>(stages_.size());
  stage_index_.emplace(std::string(stage), k);
  stage_names_.emplace_back(stage);
  stages_.emplace_back();
  return k;
}

LatencyStats::Key LatencyStats::dropKeyLocked(std::string_view reason) {
  auto it = drop_index_.find(reason);
  if (it != drop_index_.end()) return it->second;
  const auto k = static_cast<Key>(drops_.size());
  drop_index_.emplace(std::string(reason), k);
  drop_names_.emplace_back(reason);
  drops_.push_back(0);
  return k;
}

LatencyStats::Key LatencyStats::stageKey(std::string_view stage) {
  std::lock_guard<std::mutex> lock(mu_);
  return stageKeyLocked(stage);
}

LatencyStats::Key LatencyStats::dropKey(std::string_view reason) {
  std::lock_guard<std::mutex> lock(mu_);
  return dropKeyLocked(reason);
}

void LatencyStats::record(std::string_view stage, double ms) {
  std::lock_guard<std::mutex> lock(mu_);
  stages_[stageKeyLocked(stage)].add(ms);
}

void LatencyStats::record(Key stage, double ms) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stage < stages_.size()) stages_[stage].add(ms);
}

void LatencyStats::drop(std::string_view reason, std::uint64_t n) {
  std::lock_guard<std::mutex> lock(mu_);
  drops_[dropKeyLocked(reason)] += n;
}

void LatencyStats::drop(Key reason, std::uint64_t n) {
  std::lock_guard<std::mutex> lock(mu_);
  if (reason < drops_.size()) drops_[reason] += n;
}

std::vector<StageLatency> LatencyStats::summary() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<StageLatency> out;
  for (std::size_t i = 0; i < stages_.size(); ++i) {
    const LatencyHistogram& h = stages_[i];
    if (h.count() == 0) continue;  // registered, never recorded
    StageLatency s;
    s.stage = stage_names_[i];
    s.count = h.count();
    s.mean_ms = h.mean();
    s.p50_ms = h.percentile(50);
    s.p95_ms = h.percentile(95);
    s.p99_ms = h.percentile(99);
    s.max_ms = h.max();
    out.push_back(s);
  }
  return out;
}

std::map<std::string, std::uint64_t> LatencyStats::drops() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::map<std::string, std::uint64_t> out;
  for (std::size_t i = 0; i < drops_.size(); ++i)
    if (drops_[i] > 0) out[drop_names_[i]] = drops_[i];
  return out;
}

std::uint64_t LatencyStats::dropCount(std::string_view reason) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = drop_index_.find(reason);
  return it == drop_index_.end() ? 0 : drops_[it->second];
}

std::size_t LatencyStats::memoryBytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::size_t n = 0;
  for (const auto& h : stages_) n += h.memoryBytes();
  return n;
}

std::string LatencyStats::table() const {
  const auto rows = summary();
  const auto d = drops();
  std::size_t w = 5;
  for (const auto& r : rows) w = std::max(w, r.stage.size());
  for (const auto& [k, v] : d) w = std::max(w, k.size());
  const int iw = static_cast<int>(w);
  char buf[256];
  std::string out;
  std::snprintf(buf, sizeof buf, "%-*s %9s %10s %10s %10s %10s %10s\n", iw, "stage", "count", "mean ms",
                "p50 ms", "p95 ms", "p99 ms", "max ms");
  out += buf;
  for (const auto& r : rows) {
    std::snprintf(buf, sizeof buf, "%-*s %9llu %10.3f %10.3f %10.3f %10.3f %10.3f\n", iw, r.stage.c_str(),
                  static_cast<unsigned long long>(r.count), r.mean_ms, r.p50_ms, r.p95_ms, r.p99_ms,
                  r.max_ms);
    out += buf;
  }
  if (!d.empty()) {
    std::snprintf(buf, sizeof buf, "%-*s %9s\n", iw, "drops", "count");
    out += buf;
    for (const auto& [k, v] : d) {
      std::snprintf(buf, sizeof buf, "%-*s %9llu\n", iw, k.c_str(), static_cast<unsigned long long>(v));
      out += buf;
    }
  }
  return out;
}

nlohmann::json LatencyStats::json() const {
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& r : summary()) {
    stages[r.stage] = {{"count", r.count},   {"mean_ms", r.mean_ms}, {"p50_ms", r.p50_ms},
                       {"p95_ms", r.p95_ms}, {"p99_ms", r.p99_ms},   {"max_ms", r.max_ms}};
  }
  nlohmann::json d = nlohmann::json::object();
  for (const auto& [k, v] : drops()) d[k] = v;
  return {{"stages", stages}, {"drops", d}};
}

void LatencyStats::clear() {
  std::lock_guard<std::mutex> lock(mu_);
  // Handles stay valid: the names stay registered, their samples and counts are emptied.
  for (auto& h : stages_) h = LatencyHistogram();
  for (auto& d : drops_) d = 0;
}

}  // namespace sd
