#include "stages/prefetcher.h"

#include <cmath>
#include <opencv2/core.hpp>
#include <stdexcept>

// GCC cannot instrument the queue's std::atomic_thread_fence under ThreadSanitizer and says so (-Wtsan).
#pragma GCC diagnostic push
#if defined(__SANITIZE_THREAD__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wtsan"
#endif
#if __has_include(<concurrentqueue/moodycamel/blockingconcurrentqueue.h>)
#include <concurrentqueue/moodycamel/blockingconcurrentqueue.h>
#elif __has_include(<concurrentqueue/blockingconcurrentqueue.h>)
#include <concurrentqueue/blockingconcurrentqueue.h>
#else
#include <blockingconcurrentqueue.h>
#endif
#pragma GCC diagnostic pop

#include "core/geodesy.h"
#include "core/trace.h"
#include "io/provider_view_source.h"

namespace sd {

namespace {
constexpr std::size_t kMaxFailureReasons = 32;  // distinct reason texts kept; the rest count as "other"
constexpr std::size_t kMaxRememberedFailures = 10000;
}  // namespace

class PrefetchEngine::Queue : public moodycamel::BlockingConcurrentQueue<PrefetchEngine::Item> {};

std::string PrefetcherOptions::check() const {
  if (!(horizon_s >= 0)) return "horizon_s must be >= 0";
  if (!(step_m > 0)) return "step_m must be > 0";
  if (!(first_m >= 0)) return "first_m must be >= 0";
  if (max_positions < 1) return "max_positions must be >= 1";
  if (max_queued < 1) return "max_queued must be >= 1";
  if (!(failure_retry_s >= 0)) return "failure_retry_s must be >= 0";
  if (cache_mb < 1) return "cache_mb must be >= 1";
  return {};
}

std::uint64_t PrefetchCounters::failureCount() const {
  std::uint64_t n = 0;
  for (const auto& [k, v] : failures) n += v;
  return n;
}

PrefetchEngine::PrefetchEngine(PrefetcherOptions options, const ViewSource& source, ViewCacheBase& cache,
                               Planner planner, Prepare prepare)
    : opt_(options),
      source_(source),
      filler_(dynamic_cast<const ViewFiller*>(&source)),
      cache_(cache),
      planner_(std::move(planner)),
      prepare_(std::move(prepare)),
      queue_(std::make_unique<Queue>()) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("prefetch: " + err);
  if (!planner_) throw std::invalid_argument("prefetch: a planner callback is required");
  if (!prepare_) throw std::invalid_argument("prefetch: a prepare callback is required");
  worker_ = std::thread([this] { run(); });
}

PrefetchEngine::~PrefetchEngine() { shutdown(); }

std::vector<GeoPose> PrefetchEngine::predict(const GeoPose& pose, double speed_mps) const {
  const double reach = std::max(0.0, std::isfinite(speed_mps) ? speed_mps : 0.0) * opt_.horizon_s;
  std::vector<GeoPose> out;
  for (int k = 0; k < opt_.max_positions; ++k) {
    const double d = opt_.first_m + k * opt_.step_m;
    if (k > 0 && d > reach + 1e-9) break;  // the first position is always planned, even when standing
    GeoPose p = pose;
    if (d > 0) {
      const LatLon ll = destination(pose.lat_deg, pose.lon_deg, pose.heading_deg, d);
      p.lat_deg = ll.lat_deg;
      p.lon_deg = ll.lon_deg;
    }
    out.push_back(p);
  }
  return out;
}

std::size_t PrefetchEngine::ahead(const GeoPose& pose, double speed_mps) {
  TraceScope scope("prefetch.ahead", "prefetch");
  std::vector<ViewRequest> reqs;
  std::uint64_t offered = 0, queued = 0;
  for (const GeoPose& p : predict(pose, speed_mps)) {
    std::vector<ViewRequest> r = planner_(p);
    if (filler_ && !r.empty()) {
      // The predicted position itself, at the live camera's shape (the planner's requests carry it).
      ViewRequest f = r.front();
      f.lat_deg = p.lat_deg;
      f.lon_deg = p.lon_deg;
      f.heading_deg = wrap360(p.heading_deg);
      f.pitch_deg = 0;
      ++offered;
      queued += filler_->want(f) ? 1 : 0;
    }
    reqs.insert(reqs.end(), r.begin(), r.end());
  }
  if (offered > 0) {
    std::lock_guard<std::mutex> lock(mu_);
    c_.fills_offered += offered;
    c_.fills_queued += queued;
  }
  return request(reqs);
}

std::size_t PrefetchEngine::request(const std::vector<ViewRequest>& requests) {
  // Keys first, outside the lock: a source may need a while to say which view a request gets.
  std::vector<std::string> keys;
  keys.reserve(requests.size());
  for (const auto& r : requests) keys.push_back(source_.viewKey(r));
  const Nanos now = steadyNowNs();
  const Nanos retry_ns = sToNs(opt_.failure_retry_s);
  std::size_t n = 0;
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_) return 0;
  for (std::size_t i = 0; i < requests.size(); ++i) {
    const std::string& key = keys[i];
    if (key.empty()) {
      ++c_.no_view;
      continue;
    }
    if (in_flight_.count(key)) {
      ++c_.already_in_flight;
      continue;
    }
    if (cache_.touch(key)) {  // about to be needed: keep it from being evicted
      ++c_.already_cached;
      continue;
    }
    if (const auto f = failed_.find(key); f != failed_.end()) {
      if (now - f->second.at_ns < retry_ns) {
        ++c_.recently_failed;
        continue;
      }
      failed_.erase(f);
    }
    if (queued_ >= static_cast<std::size_t>(opt_.max_queued)) {
      ++c_.backlog_full;
      continue;
    }
    in_flight_.insert(key);
    ++queued_;
    ++c_.requested;
    ++n;
    queue_->enqueue(Item{key, requests[i], false});
  }
  if (Trace::global().enabled()) Trace::global().counter("prefetch", {{"queued", queued_}});
  return n;
}

void PrefetchEngine::run() {
  Trace::global().nameThread("prefetch-io");
  for (;;) {
    Item item;
    queue_->wait_dequeue(item);
    if (item.stop) return;
    {
      std::lock_guard<std::mutex> lock(mu_);
      --queued_;
      if (stopping_) {
        ++c_.cancelled;
        in_flight_.erase(item.key);
        if (in_flight_.empty()) idle_cv_.notify_all();
        continue;
      }
    }
    std::string failure;
    Prepared prepared;
    try {
      TraceScope scope("prefetch.fetch", "io");
      ViewResult vr = source_.fetch(item.req);
      if (!vr.view) {
        failure = "fetch: " + (vr.reason.empty() ? std::string("no view") : vr.reason);
      } else {
        TraceScope prep("prefetch.prepare", "io");
        prepared = prepare_(item.req, std::move(*vr.view));
        if (!prepared.value) {
          failure = "prepare: " + (prepared.failure.empty() ? std::string("no value") : prepared.failure);
        }
      }
    } catch (const cv::Exception& e) {
      failure = "exception: " + e.msg;
    } catch (const std::exception& e) {
      failure = std::string("exception: ") + e.what();
    } catch (...) {
      failure = "exception: unknown";
    }
    std::lock_guard<std::mutex> lock(mu_);
    if (failure.empty()) {
      if (cache_.putErased(item.key, std::move(prepared.value), prepared.bytes)) {
        ++c_.fetched;
      } else {
        failure = "too_large: the prepared view exceeds the cache budget";
      }
    }
    if (!failure.empty()) finish(item.key, std::move(failure));
    in_flight_.erase(item.key);
    if (in_flight_.empty()) idle_cv_.notify_all();
    if (Trace::global().enabled()) Trace::global().counter("prefetch", {{"queued", queued_}});
  }
}

std::string PrefetchEngine::bucket(const std::string& reason) {
  if (c_.failures.count(reason) || c_.failures.size() < kMaxFailureReasons) return reason;
  return "other";
}

void PrefetchEngine::finish(const std::string& key, std::string failure) {
  ++c_.failures[bucket(failure)];
  if (failed_.size() >= kMaxRememberedFailures) failed_.clear();  // only a retry hint; forgetting is safe
  failed_[key] = {steadyNowNs(), std::move(failure)};
}

PrefetchEngine::Got PrefetchEngine::get(const std::string& key) {
  std::lock_guard<std::mutex> lock(mu_);
  if (key.empty()) {
    ++c_.failed_gets;
    return {PrefetchStatus::kFailed, nullptr, "the source has no view for this request"};
  }
  if (auto v = cache_.getErased(key)) {
    ++c_.hits;
    return {PrefetchStatus::kHit, std::move(v), {}};
  }
  if (in_flight_.count(key)) {
    ++c_.late;
    return {PrefetchStatus::kLate, nullptr, {}};
  }
  if (const auto f = failed_.find(key);
      f != failed_.end() && steadyNowNs() - f->second.at_ns < sToNs(opt_.failure_retry_s)) {
    ++c_.failed_gets;
    return {PrefetchStatus::kFailed, nullptr, f->second.reason};
  }
  ++c_.misses;
  return {PrefetchStatus::kMiss, nullptr, {}};
}

PrefetchCounters PrefetchEngine::counters() const {
  PrefetchCounters c;
  {
    std::lock_guard<std::mutex> lock(mu_);
    c = c_;
  }
  c.evictions = cache_.counters().evictions;
  return c;
}

std::size_t PrefetchEngine::pending() const {
  std::lock_guard<std::mutex> lock(mu_);
  return in_flight_.size();
}

void PrefetchEngine::waitIdle() {
  std::unique_lock<std::mutex> lock(mu_);
  idle_cv_.wait(lock, [this] { return in_flight_.empty(); });
}

void PrefetchEngine::requestStop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return;
    stopping_ = true;
  }
  queue_->enqueue(Item{{}, {}, true});  // behind everything queued: those are cancelled on the way
}

void PrefetchEngine::shutdown() {
  requestStop();
  std::call_once(joined_, [this] {
    if (worker_.joinable()) worker_.join();
  });
}

}  // namespace sd
