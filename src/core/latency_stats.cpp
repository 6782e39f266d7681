#include "core/latency_stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace sd {

double LatencyStats::percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(v.size()));
  const auto k = static_cast<std::size_t>(std::max(rank, 1.0)) - 1;
  return v[std::min(k, v.size() - 1)];
}

void LatencyStats::record(std::string_view stage, double ms) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = samples_.find(stage);
  if (it == samples_.end()) {
    it = samples_.emplace(std::string(stage), std::vector<double>{}).first;
    order_.emplace_back(stage);
  }
  it->second.push_back(ms);
}

void LatencyStats::drop(std::string_view reason, std::uint64_t n) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = drops_.find(reason);
  if (it == drops_.end()) it = drops_.emplace(std::string(reason), 0).first;
  it->second += n;
}

std::vector<StageLatency> LatencyStats::summary() const {
  std::vector<std::pair<std::string, std::vector<double>>> copy;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& name : order_) copy.emplace_back(name, samples_.find(name)->second);
  }
  std::vector<StageLatency> out;
  for (auto& [name, v] : copy) {
    StageLatency s;
    s.stage = name;
    s.count = v.size();
    double sum = 0;
    for (double x : v) sum += x;
    s.mean_ms = v.empty() ? 0.0 : sum / static_cast<double>(v.size());
    std::sort(v.begin(), v.end());
    auto rank = [&](double p) {
      const auto k =
          static_cast<std::size_t>(std::max(std::ceil(p / 100.0 * static_cast<double>(v.size())), 1.0));
      return v[std::min(k, v.size()) - 1];
    };
    if (!v.empty()) {
      s.p50_ms = rank(50);
      s.p95_ms = rank(95);
      s.p99_ms = rank(99);
      s.max_ms = v.back();
    }
    out.push_back(s);
  }
  return out;
}

std::map<std::string, std::uint64_t> LatencyStats::drops() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {drops_.begin(), drops_.end()};
}

std::uint64_t LatencyStats::dropCount(std::string_view reason) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = drops_.find(reason);
  return it == drops_.end() ? 0 : it->second;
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
  order_.clear();
  samples_.clear();
  drops_.clear();
}

}  // namespace sd
