#pragma once
// Fetches database imagery ahead of the vehicle, so that scoring finds its views in the cache.
//
// ahead(pose, speed) predicts the positions along the heading for the next horizon_s seconds (every step_m
// metres, sd::destination), turns each into view requests through the planner (the lead's CandidateSearch
// supplies the grid/angle requests), and enqueues those whose view is neither cached, nor queued or being
// fetched, nor failed recently. ONE I/O thread owned by the prefetcher pops them (moodycamel
// BlockingConcurrentQueue; it blocks while idle, no polling), fetches the view from the ViewSource, runs the
// prepare callback (features, lane masks) and puts the result into the ViewCache, where the scoring stage
// finds it with get(): a hit, a miss, "late" (queued or being fetched) or "failed" (with the reason).
//
// Every enqueued request ends exactly once as fetched, as a failure (by reason) or as cancelled at shutdown;
// counters() adds up exactly. Not a stage (it owns a thread), but ahead() and get() never block on I/O.
//
// A source that can be filled from the network (a ViewFiller: an imagery store with a provider behind it,
// io/provider_view_source.h) is offered each predicted position by ahead() (the live camera's shape, the
// predicted heading): it queues what it lacks for its own fill thread and never blocks here. Views it stores
// appear as keys in a later plan and are fetched and prepared like any other.
#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "core/geo_pose.h"
#include "core/time.h"
#include "io/view_cache.h"
#include "io/view_source.h"

namespace sd {

class ViewFiller;  // io/provider_view_source.h

struct PrefetcherOptions {
  double horizon_s = 3.0;         ///< predict positions this far ahead (seconds at the current speed)
  double step_m = 10.0;           ///< distance between predicted positions
  double first_m = 0.0;           ///< distance of the first predicted position (0 = where the vehicle is)
  int max_positions = 16;         ///< at most this many predicted positions per ahead() call
  int max_queued = 512;           ///< requests waiting for the I/O thread; beyond, new ones are refused
  double failure_retry_s = 10.0;  ///< a view whose fetch failed is not requested again for this long
  int cache_mb = 512;             ///< byte budget of the view cache, MiB

  template <class V>
  void visit(V& v) {
    v("horizon_s", horizon_s);
    v("step_m", step_m);
    v("first_m", first_m);
    v("max_positions", max_positions);
    v("max_queued", max_queued);
    v("failure_retry_s", failure_retry_s);
    v("cache_mb", cache_mb);
  }
  std::string check() const;
};

struct PrefetchCounters {
  std::uint64_t requested = 0;          ///< requests handed to the I/O thread
  std::uint64_t already_cached = 0;     ///< planned requests whose view was in the cache
  std::uint64_t already_in_flight = 0;  ///< planned requests whose view was queued or being fetched
  std::uint64_t recently_failed = 0;    ///< planned requests whose view failed less than failure_retry_s ago
  std::uint64_t backlog_full = 0;       ///< planned requests refused because max_queued were waiting
  std::uint64_t no_view = 0;            ///< planned requests for which the source has no view (empty key)
  std::uint64_t fetched = 0;            ///< fetched, prepared and put into the cache
  std::uint64_t cancelled = 0;          ///< still queued at shutdown
  std::uint64_t hits = 0;               ///< get(): in the cache
  std::uint64_t misses = 0;             ///< get(): never requested (or evicted since)
  std::uint64_t late = 0;               ///< get(): queued or being fetched
  std::uint64_t failed_gets = 0;        ///< get(): the fetch failed recently
  std::uint64_t evictions = 0;          ///< views the cache dropped for its budget
  std::uint64_t fills_offered = 0;      ///< predicted positions offered to a fillable source
  std::uint64_t fills_queued = 0;       ///< of those, queued by it for the network (the rest known)
  std::map<std::string, std::uint64_t> failures;  ///< fetch/prepare failures by reason

  std::uint64_t failureCount() const;
};

enum class PrefetchStatus { kHit, kMiss, kLate, kFailed };

/// The type-erased engine behind Prefetcher<T>: the thread, the queue, the bookkeeping.
class PrefetchEngine {
 public:
  using Planner = std::function<std::vector<ViewRequest>(const GeoPose&)>;
  struct Prepared {
    std::shared_ptr<const void> value;  ///< null on failure
    std::size_t bytes = 0;              ///< cost in the cache
    std::string failure;                ///< why there is no value
  };
  using Prepare = std::function<Prepared(const ViewRequest&, View&&)>;
  struct Got {
    PrefetchStatus status = PrefetchStatus::kMiss;
    std::shared_ptr<const void> value;
    std::string reason;  ///< kFailed: why
  };

  /// Starts the I/O thread. Throws std::invalid_argument when the options are wrong.
  PrefetchEngine(PrefetcherOptions options, const ViewSource& source, ViewCacheBase& cache, Planner planner,
                 Prepare prepare);
  ~PrefetchEngine();
  PrefetchEngine(const PrefetchEngine&) = delete;
  PrefetchEngine& operator=(const PrefetchEngine&) = delete;

  std::vector<GeoPose> predict(const GeoPose& pose, double speed_mps) const;
  std::size_t ahead(const GeoPose& pose, double speed_mps);
  std::size_t request(const std::vector<ViewRequest>& requests);
  Got get(const std::string& key);

  PrefetchCounters counters() const;
  std::size_t pending() const;
  void waitIdle();
  void requestStop();
  void shutdown();

 private:
  struct Item {
    std::string key;
    ViewRequest req;
    bool stop = false;
  };
  struct Failure {
    Nanos at_ns;
    std::string reason;
  };
  class Queue;  // moodycamel::BlockingConcurrentQueue<Item>, kept out of this header

  void run();
  void finish(const std::string& key, std::string failure);
  std::string bucket(const std::string& reason);

  const PrefetcherOptions opt_;
  const ViewSource& source_;
  const ViewFiller* filler_ = nullptr;  // source_ when it can be filled from the network
  ViewCacheBase& cache_;
  Planner planner_;
  Prepare prepare_;
  std::unique_ptr<Queue> queue_;

  mutable std::mutex mu_;
  std::condition_variable idle_cv_;
  std::unordered_set<std::string> in_flight_;  // queued or being fetched
  std::unordered_map<std::string, Failure> failed_;
  std::size_t queued_ = 0;  // in_flight_ not yet popped
  bool stopping_ = false;
  PrefetchCounters c_;
  std::once_flag joined_;
  std::thread worker_;  // last: starts when everything above is ready
};

/// The typed prefetcher: the cache holds shared_ptr<const T> made by `prepare` from a fetched View.
template <class T>
class Prefetcher {
 public:
  using Planner = PrefetchEngine::Planner;
  struct Prepared {
    std::shared_ptr<const T> value;  ///< null on failure
    std::size_t bytes = 0;           ///< cost in the cache
    std::string failure;             ///< why there is no value
  };
  using Prepare = std::function<Prepared(const ViewRequest&, View&&)>;
  struct Got {
    PrefetchStatus status = PrefetchStatus::kMiss;
    std::shared_ptr<const T> value;
    std::string reason;
  };

  Prefetcher(PrefetcherOptions options, const ViewSource& source, Planner planner, Prepare prepare)
      : source_(source),
        cache_(static_cast<std::size_t>(std::max(0, options.cache_mb)) << 20),
        engine_(options, source, cache_.base(), std::move(planner), erase(std::move(prepare))) {}

  /// Predicted poses of ahead(): along the heading at first_m, first_m + step_m, ... <= speed * horizon_s.
  std::vector<GeoPose> predict(const GeoPose& pose, double speed_mps) const {
    return engine_.predict(pose, speed_mps);
  }
  /// Plans and enqueues the views ahead of `pose`; returns the number of requests enqueued.
  std::size_t ahead(const GeoPose& pose, double speed_mps) { return engine_.ahead(pose, speed_mps); }
  /// Enqueues given requests (same filtering as ahead()); returns the number enqueued.
  std::size_t request(const std::vector<ViewRequest>& requests) { return engine_.request(requests); }

  Got get(const std::string& key) {
    PrefetchEngine::Got g = engine_.get(key);
    return {g.status, std::static_pointer_cast<const T>(g.value), std::move(g.reason)};
  }
  Got get(const ViewRequest& req) { return get(source_.viewKey(req)); }

  PrefetchCounters counters() const { return engine_.counters(); }
  CacheCounters cacheCounters() const { return cache_.counters(); }
  ViewCache<T>& cache() { return cache_; }
  /// Requests queued or being fetched.
  std::size_t pending() const { return engine_.pending(); }
  /// Blocks until nothing is queued or being fetched (lossless replay, tests).
  void waitIdle() { engine_.waitIdle(); }
  /// Makes the I/O thread drop what is queued and stop after the current fetch; does not wait.
  void requestStop() { engine_.requestStop(); }
  /// requestStop() and waits for the thread; idempotent. Also done by the destructor.
  void shutdown() { engine_.shutdown(); }

 private:
  static PrefetchEngine::Prepare erase(Prepare p) {
    return [p = std::move(p)](const ViewRequest& r, View&& v) -> PrefetchEngine::Prepared {
      Prepared t = p(r, std::move(v));
      return {std::move(t.value), t.bytes, std::move(t.failure)};
    };
  }

  const ViewSource& source_;
  ViewCache<T> cache_;  // declared before the engine: the I/O thread stops before the cache goes
  PrefetchEngine engine_;
};

/// A prepare callback for Prefetcher<View>: the fetched view as it is, costed by viewBytes().
inline Prefetcher<View>::Prepared keepView(const ViewRequest&, View&& v) {
  const std::size_t bytes = viewBytes(v);
  return {std::make_shared<const View>(std::move(v)), bytes, {}};
}

}  // namespace sd
