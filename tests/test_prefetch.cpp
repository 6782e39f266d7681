// ViewCache (LRU within a byte budget) and the Prefetcher (one I/O thread) against a fake ViewSource.
// Concurrent: run it under ThreadSanitizer too (label "tsan"). No sleeps: a gate blocks the fake fetch
// until the test opens it, waitIdle() waits for the I/O thread.
#include <doctest/doctest.h>

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <latch>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <thread>

#include "core/geodesy.h"
#include "io/view_cache.h"
#include "stages/prefetcher.h"

using namespace sd;

namespace {

// Blocks fetches until opened; counts the fetches that reached it.
class Gate {
 public:
  void enter() {
    std::unique_lock<std::mutex> l(m_);
    ++entered_;
    cv_.notify_all();
    cv_.wait(l, [&] { return open_; });
  }
  void waitEntered(int n) {
    std::unique_lock<std::mutex> l(m_);
    cv_.wait(l, [&] { return entered_ >= n; });
  }
  void open() {
    std::lock_guard<std::mutex> l(m_);
    open_ = true;
    cv_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  bool open_ = false;
  int entered_ = 0;
};

class FakeSource : public ViewSource {
 public:
  std::string viewKey(const ViewRequest& r) const override {
    if (r.fov_deg <= 0) return "";  // "no imagery there"
    char buf[160];
    std::snprintf(buf, sizeof buf, "%.7f,%.7f,%.2f,%.2f,%dx%d", r.lat_deg, r.lon_deg, r.heading_deg,
                  r.pitch_deg, r.width, r.height);
    return buf;
  }
  ViewResult fetch(const ViewRequest& r) const override {
    const std::string key = viewKey(r);
    {
      std::lock_guard<std::mutex> l(mu_);
      ++calls_[key];
    }
    if (gate) gate->enter();
    if (fails && fails(r)) return {std::nullopt, "no imagery"};
    View v;
    v.key = key;
    v.source = "fake";
    v.pose = {r.lat_deg, r.lon_deg, 0.0, r.heading_deg, r.pitch_deg, 0.0};
    v.fov_deg = r.fov_deg;
    v.image = cv::Mat(r.height, r.width, CV_8UC3, cv::Scalar(10, 20, 30));
    return {std::move(v), {}};
  }
  std::string describe() const override { return "fake source"; }

  int total() const {
    std::lock_guard<std::mutex> l(mu_);
    int n = 0;
    for (const auto& [k, c] : calls_) n += c;
    return n;
  }
  std::map<std::string, int> calls() const {
    std::lock_guard<std::mutex> l(mu_);
    return calls_;
  }

  Gate* gate = nullptr;
  std::function<bool(const ViewRequest&)> fails;

 private:
  mutable std::mutex mu_;
  mutable std::map<std::string, int> calls_;
};

// Two views per position, 10 degrees either side of the heading, like a small angle search.
std::vector<ViewRequest> twoAngles(const GeoPose& p) {
  std::vector<ViewRequest> out;
  for (double dh : {-10.0, 10.0}) {
    ViewRequest r;
    r.lat_deg = p.lat_deg;
    r.lon_deg = p.lon_deg;
    r.heading_deg = wrap360(p.heading_deg + dh);
    r.pitch_deg = p.pitch_deg;
    r.width = 64;
    r.height = 48;
    out.push_back(r);
  }
  return out;
}

const GeoPose kStart{44.9745, -93.2705, 0.0, 0.0, -2.0, 0.0};  // heading north: geodesics chain exactly

PrefetcherOptions opts(double horizon_s = 3.0, double step_m = 10.0) {
  PrefetcherOptions o;
  o.horizon_s = horizon_s;
  o.step_m = step_m;
  return o;
}

void checkBalanced(const PrefetchCounters& c) {
  CHECK(c.requested == c.fetched + c.failureCount() + c.cancelled);
}

}  // namespace

TEST_CASE("view cache: LRU order, byte budget, exact counters") {
  ViewCache<int> cache(1000);
  auto v = [](int x) { return std::make_shared<const int>(x); };
  CHECK(cache.put("a", v(1), 400));
  CHECK(cache.put("b", v(2), 400));
  CHECK(cache.put("c", v(3), 400));  // 1200 > 1000: "a" goes
  CHECK_FALSE(cache.contains("a"));
  REQUIRE(cache.get("b"));           // "b" is now the most recent
  CHECK(cache.put("d", v(4), 400));  // evicts "c", the least recent
  CHECK(cache.keysByRecency() == std::vector<std::string>{"d", "b"});
  CHECK(*cache.get("d") == 4);
  CHECK_FALSE(cache.get("c"));
  CHECK_FALSE(cache.put("huge", v(5), 1001));  // larger than the whole budget: refused, nothing evicted
  CHECK(cache.put("b", v(20), 100));           // replacement
  CHECK(*cache.get("b") == 20);
  CHECK(cache.touch("d"));
  CHECK_FALSE(cache.touch("zz"));
  CHECK(cache.keysByRecency() == std::vector<std::string>{"d", "b"});
  CacheCounters c = cache.counters();
  CHECK(c.inserts == 4);
  CHECK(c.replacements == 1);
  CHECK(c.evictions == 2);
  CHECK(c.rejected == 1);
  CHECK(c.hits == 3);
  CHECK(c.misses == 1);
  CHECK(c.entries == 2);
  CHECK(c.bytes == 500);
  CHECK(c.budget_bytes == 1000);

  // A reader keeps its entry alive through an eviction.
  std::shared_ptr<const int> held = cache.get("b");
  CHECK(cache.put("e", v(6), 1000));  // evicts both
  CHECK(cache.keysByRecency() == std::vector<std::string>{"e"});
  CHECK(*held == 20);
  CHECK(cache.erase("e"));
  CHECK_FALSE(cache.erase("e"));
  CHECK(cache.counters().bytes == 0);
}

TEST_CASE("view cache: concurrent readers and writers stay within the budget") {
  ViewCache<std::vector<char>> cache(50 * 1000);
  const int kThreads = 4, kN = 3000;
  std::latch start(kThreads);
  std::atomic<int> over{0};
  std::vector<std::thread> ts;
  for (int k = 0; k < kThreads; ++k) {
    ts.emplace_back([&, k] {
      start.arrive_and_wait();
      for (int i = 0; i < kN; ++i) {
        const std::string key = std::to_string((k * 7 + i) % 200);
        if (auto e = cache.get(key)) {
          if (e->size() != 1000) ++over;
        } else {
          cache.put(key, std::make_shared<const std::vector<char>>(1000, 'x'), 1000);
        }
        if (cache.counters().bytes > 50 * 1000) ++over;
      }
    });
  }
  for (auto& t : ts) t.join();
  const CacheCounters c = cache.counters();
  CHECK(over == 0);
  CHECK(c.hits + c.misses == static_cast<std::uint64_t>(kThreads * kN));
  CHECK(c.inserts + c.replacements == c.misses);  // every miss was followed by one put
  CHECK(c.entries == c.inserts - c.evictions);
  CHECK(c.bytes == c.entries * 1000);
}

TEST_CASE("prefetch: predicted positions lie along the heading at the step distances") {
  FakeSource src;
  PrefetcherOptions o = opts(2.0, 5.0);
  Prefetcher<View> pf(o, src, twoAngles, keepView);
  const GeoPose p{44.9745, -93.2705, 250.0, 37.0, -1.5, 0.5};
  const auto pos = pf.predict(p, 15.0);  // reach 30 m: 0, 5, ..., 30
  REQUIRE(pos.size() == 7);
  for (std::size_t k = 0; k < pos.size(); ++k) {
    CHECK(distanceM(p.lat_deg, p.lon_deg, pos[k].lat_deg, pos[k].lon_deg) ==
          doctest::Approx(5.0 * static_cast<double>(k)).epsilon(1e-9));
    if (k > 0)
      CHECK(bearingDeg(p.lat_deg, p.lon_deg, pos[k].lat_deg, pos[k].lon_deg) == doctest::Approx(37.0));
    CHECK(pos[k].heading_deg == 37.0);
    CHECK(pos[k].pitch_deg == -1.5);
    CHECK(pos[k].alt_m == 250.0);
  }
  CHECK(pf.predict(p, 0.0).size() == 1);  // standing: the current position only
  CHECK(pf.predict(p, std::nan("")).size() == 1);
  CHECK(pf.predict(p, 1000.0).size() == 16);  // max_positions

  PrefetcherOptions far = opts(3.0, 10.0);
  far.first_m = 20.0;
  Prefetcher<View> pf2(far, src, twoAngles, keepView);
  const auto f = pf2.predict(p, 10.0);  // 20 and 30 m
  REQUIRE(f.size() == 2);
  CHECK(distanceM(p.lat_deg, p.lon_deg, f[0].lat_deg, f[0].lon_deg) == doctest::Approx(20.0));
  CHECK(distanceM(p.lat_deg, p.lon_deg, f[1].lat_deg, f[1].lon_deg) == doctest::Approx(30.0));

  PrefetcherOptions bad;
  bad.step_m = 0;
  CHECK(bad.check().find("step_m") == 0);
  CHECK_THROWS_AS(Prefetcher<View>(bad, src, twoAngles, keepView), std::invalid_argument);
}

TEST_CASE("prefetch: repeated ahead() calls do not duplicate work") {
  FakeSource src;
  Prefetcher<View> pf(opts(), src, twoAngles, keepView);
  CHECK(pf.ahead(kStart, 10.0) == 8);  // 4 positions (0..30 m) x 2 angles
  pf.waitIdle();
  CHECK(src.total() == 8);
  CHECK(pf.ahead(kStart, 10.0) == 0);  // all cached
  const LatLon moved = destination(kStart.lat_deg, kStart.lon_deg, 0.0, 10.0);
  GeoPose next = kStart;
  next.lat_deg = moved.lat_deg;
  next.lon_deg = moved.lon_deg;
  CHECK(pf.ahead(next, 10.0) == 2);  // 10..40 m: only 40 m is new
  pf.waitIdle();
  CHECK(src.total() == 10);
  for (const auto& [k, n] : src.calls()) CHECK(n == 1);
  const PrefetchCounters c = pf.counters();
  CHECK(c.requested == 10);
  CHECK(c.fetched == 10);
  CHECK(c.already_cached == 8 + 6);
  CHECK(c.already_in_flight == 0);
  checkBalanced(c);

  // While the I/O thread is busy, a second call finds everything in flight.
  Gate gate;
  FakeSource slow;
  slow.gate = &gate;
  Prefetcher<View> pf2(opts(), slow, twoAngles, keepView);
  CHECK(pf2.ahead(kStart, 10.0) == 8);
  gate.waitEntered(1);
  CHECK(pf2.ahead(kStart, 10.0) == 0);
  CHECK(pf2.counters().already_in_flight == 8);
  CHECK(pf2.pending() == 8);
  gate.open();
  pf2.waitIdle();
  CHECK(slow.total() == 8);
  CHECK(pf2.pending() == 0);

  // The same request twice in one plan is fetched once; an empty key is "no view", never fetched.
  FakeSource src3;
  Prefetcher<View> pf3(
      opts(0.0), src3,
      [](const GeoPose& p) {
        auto r = twoAngles(p);
        r.push_back(r[0]);
        r.push_back(r[0]);
        r.back().fov_deg = 0;
        return r;
      },
      keepView);
  CHECK(pf3.ahead(kStart, 0.0) == 2);
  pf3.waitIdle();
  CHECK(pf3.counters().already_in_flight + pf3.counters().already_cached == 1);
  CHECK(pf3.counters().no_view == 1);
  CHECK(src3.total() == 2);
}

TEST_CASE("prefetch: get() says hit, miss, late or failed, failures by reason, retries") {
  Gate gate;
  FakeSource src;
  src.gate = &gate;
  src.fails = [](const ViewRequest& r) { return r.heading_deg == 10.0; };  // the right-hand views fail
  PrefetcherOptions o = opts();
  o.failure_retry_s = 3600;
  Prefetcher<View> pf(o, src, twoAngles, keepView);
  const auto reqs = twoAngles(kStart);  // [0] heading 350 succeeds, [1] heading 10 fails
  CHECK(pf.ahead(kStart, 10.0) == 8);
  gate.waitEntered(1);
  CHECK(pf.get(reqs[0]).status == PrefetchStatus::kLate);
  CHECK(pf.get(reqs[1]).status == PrefetchStatus::kLate);
  gate.open();
  pf.waitIdle();
  const auto hit = pf.get(reqs[0]);
  REQUIRE(hit.status == PrefetchStatus::kHit);
  CHECK(hit.value->image.size() == cv::Size(64, 48));
  CHECK(hit.value->key == src.viewKey(reqs[0]));
  const auto failed = pf.get(reqs[1]);
  CHECK(failed.status == PrefetchStatus::kFailed);
  CHECK(failed.reason == "fetch: no imagery");
  ViewRequest unknown = reqs[0];
  unknown.pitch_deg = 30;
  CHECK(pf.get(unknown).status == PrefetchStatus::kMiss);
  CHECK(pf.get(std::string()).status == PrefetchStatus::kFailed);

  CHECK(pf.ahead(kStart, 10.0) == 0);  // 4 cached, 4 failed recently
  PrefetchCounters c = pf.counters();
  CHECK(c.requested == 8);
  CHECK(c.fetched == 4);
  CHECK(c.failures.size() == 1);
  CHECK(c.failures["fetch: no imagery"] == 4);
  CHECK(c.already_cached == 4);
  CHECK(c.recently_failed == 4);
  CHECK(c.hits == 1);
  CHECK(c.misses == 1);
  CHECK(c.late == 2);
  CHECK(c.failed_gets == 2);
  checkBalanced(c);

  // Without a retry delay the failed views are asked for again.
  FakeSource src2;
  src2.fails = src.fails;
  PrefetcherOptions o2 = opts();
  o2.failure_retry_s = 0;
  Prefetcher<View> pf2(o2, src2, twoAngles, keepView);
  CHECK(pf2.ahead(kStart, 10.0) == 8);
  pf2.waitIdle();
  CHECK(pf2.ahead(kStart, 10.0) == 4);
  pf2.waitIdle();
  CHECK(pf2.counters().failures["fetch: no imagery"] == 8);
  CHECK(src2.total() == 12);
}

TEST_CASE("prefetch: prepare failures, exceptions and oversize entries are counted by reason") {
  struct Prep {
    int lanes;
  };
  FakeSource src;
  int calls = 0;  // only the I/O thread touches it
  PrefetcherOptions o = opts(0.0);
  o.cache_mb = 1;
  Prefetcher<Prep> pf(
      o, src,
      [](const GeoPose& p) {
        std::vector<ViewRequest> r;
        for (int i = 0; i < 6; ++i) {
          ViewRequest q;
          q.lat_deg = p.lat_deg;
          q.lon_deg = p.lon_deg;
          q.heading_deg = i;
          q.width = 8;
          q.height = 8;
          r.push_back(q);
        }
        return r;
      },
      [&calls](const ViewRequest& r, View&&) -> Prefetcher<Prep>::Prepared {
        ++calls;
        const int i = static_cast<int>(r.heading_deg);
        if (i == 1) return {nullptr, 0, "no lanes"};
        if (i == 2) throw std::runtime_error("boom");
        if (i == 3) return {std::make_shared<const Prep>(Prep{i}), (1u << 20) + 1, {}};
        if (i == 4) {  // an OpenCV error inside prepare
          cv::Mat out;
          cv::add(cv::Mat(2, 2, CV_8U), cv::Mat(3, 3, CV_8U), out);
        }
        return {std::make_shared<const Prep>(Prep{i}), 100, {}};
      });
  CHECK(pf.ahead(kStart, 0.0) == 6);
  pf.waitIdle();
  PrefetchCounters c = pf.counters();
  CHECK(calls == 6);
  CHECK(c.fetched == 2);
  CHECK(c.failures["prepare: no lanes"] == 1);
  CHECK(c.failures["exception: boom"] == 1);
  CHECK(c.failures["too_large: the prepared view exceeds the cache budget"] == 1);
  int cv_errors = 0;
  for (const auto& [reason, n] : c.failures)
    cv_errors += reason.find("exception: ") == 0 && reason.find("Sizes") != std::string::npos;
  CHECK(cv_errors == 1);
  CHECK(c.failureCount() == 4);
  checkBalanced(c);
  CHECK(pf.cacheCounters().rejected == 1);
  CHECK(pf.cacheCounters().bytes == 200);
  ViewRequest q;
  q.lat_deg = kStart.lat_deg;
  q.lon_deg = kStart.lon_deg;
  q.heading_deg = 5;
  q.width = q.height = 8;
  const auto got = pf.get(q);
  REQUIRE(got.status == PrefetchStatus::kHit);
  CHECK(got.value->lanes == 5);
}

TEST_CASE("prefetch: the byte budget holds and the oldest views go first") {
  FakeSource src;
  PrefetcherOptions o = opts(7.0, 10.0);  // 8 positions: 0..70 m
  o.cache_mb = 1;
  auto one = [](const GeoPose& p) {
    ViewRequest r;
    r.lat_deg = p.lat_deg;
    r.lon_deg = p.lon_deg;
    r.heading_deg = p.heading_deg;
    r.width = 320;
    r.height = 240;  // 230400 bytes of pixels: 4 views fit in 1 MiB, 5 do not
    return std::vector<ViewRequest>{r};
  };
  Prefetcher<View> pf(o, src, one, keepView);
  CHECK(pf.ahead(kStart, 10.0) == 8);
  pf.waitIdle();
  const CacheCounters cc = pf.cacheCounters();
  CHECK(cc.inserts == 8);
  CHECK(cc.evictions == 4);
  CHECK(cc.entries == 4);
  CHECK(cc.bytes <= cc.budget_bytes);
  CHECK(pf.counters().evictions == 4);
  // Fetched nearest first, so the farthest four remain, the farthest the most recent.
  const auto positions = pf.predict(kStart, 10.0);
  std::vector<std::string> expect;
  for (int k = 7; k >= 4; --k) expect.push_back(src.viewKey(one(positions[static_cast<std::size_t>(k)])[0]));
  CHECK(pf.cache().keysByRecency() == expect);
  CHECK(pf.get(one(positions[0])[0]).status == PrefetchStatus::kMiss);  // evicted: a plain miss
}

TEST_CASE("prefetch: shutdown while busy cancels the queue and joins") {
  Gate gate;
  FakeSource src;
  src.gate = &gate;
  Prefetcher<View> pf(opts(), src, twoAngles, keepView);
  CHECK(pf.ahead(kStart, 10.0) == 8);
  gate.waitEntered(1);  // the I/O thread is inside the first fetch
  pf.requestStop();
  CHECK(pf.ahead(kStart, 10.0) == 0);  // refused after the stop
  gate.open();
  pf.shutdown();
  pf.shutdown();  // idempotent
  const PrefetchCounters c = pf.counters();
  CHECK(c.requested == 8);
  CHECK(c.fetched == 1);  // the fetch in progress completes
  CHECK(c.cancelled == 7);
  checkBalanced(c);
  CHECK(src.total() == 1);
  CHECK(pf.pending() == 0);
  pf.waitIdle();  // returns at once

  // Destroying a prefetcher whose thread is inside a fetch returns once that fetch does (the gate opens from
  // another thread, before or after the destructor has begun: both must end).
  Gate gate2;
  FakeSource src2;
  src2.gate = &gate2;
  std::thread opener;
  {
    Prefetcher<View> busy(opts(), src2, twoAngles, keepView);
    busy.ahead(kStart, 10.0);
    gate2.waitEntered(1);
    opener = std::thread([&] { gate2.open(); });
  }
  opener.join();
  CHECK(src2.total() >= 1);
  CHECK(src2.total() <= 8);
}

TEST_CASE("prefetch: a full backlog refuses requests, counted") {
  Gate gate;
  FakeSource src;
  src.gate = &gate;
  PrefetcherOptions o = opts();
  o.max_queued = 3;
  Prefetcher<View> pf(o, src, twoAngles, keepView);
  CHECK(pf.request({twoAngles(kStart)[0]}) == 1);
  gate.waitEntered(1);  // popped: nothing waits in the queue now
  const LatLon moved = destination(kStart.lat_deg, kStart.lon_deg, 0.0, 100.0);
  GeoPose far = kStart;
  far.lat_deg = moved.lat_deg;
  far.lon_deg = moved.lon_deg;
  CHECK(pf.ahead(far, 10.0) == 3);
  CHECK(pf.counters().backlog_full == 5);
  gate.open();
  pf.waitIdle();
  CHECK(pf.counters().fetched == 4);
  checkBalanced(pf.counters());
}

TEST_CASE("prefetch: concurrent planners and readers, every view fetched exactly once") {
  FakeSource src;
  PrefetcherOptions o = opts(3.0, 10.0);
  o.max_queued = 100000;
  Prefetcher<View> pf(o, src, twoAngles, keepView);
  const int kThreads = 3, kSteps = 60;
  std::latch start(kThreads + 1);
  std::atomic<std::uint64_t> gets{0};
  std::vector<std::thread> ts;
  for (int k = 0; k < kThreads; ++k) {
    ts.emplace_back([&, k] {
      start.arrive_and_wait();
      for (int i = 0; i < kSteps; ++i) {
        // Three vehicles on the same road, 10 m apart; their plans overlap.
        const LatLon ll = destination(kStart.lat_deg, kStart.lon_deg, 0.0, 10.0 * (i + k));
        GeoPose p = kStart;
        p.lat_deg = ll.lat_deg;
        p.lon_deg = ll.lon_deg;
        pf.ahead(p, 10.0);
        for (const auto& r : twoAngles(p)) {
          pf.get(r);
          ++gets;
        }
      }
    });
  }
  ts.emplace_back([&] {
    start.arrive_and_wait();
    for (int i = 0; i < 200; ++i) (void)pf.counters();
  });
  for (auto& t : ts) t.join();
  pf.waitIdle();
  const PrefetchCounters c = pf.counters();
  const auto calls = src.calls();
  for (const auto& [key, n] : calls) REQUIRE(n == 1);
  CHECK(c.requested == calls.size());
  CHECK(c.fetched == c.requested);
  CHECK(c.evictions == 0);
  // Positions 0 .. (kSteps - 1 + kThreads - 1 + 3) * 10 m, two views each.
  CHECK(calls.size() == 2 * (kSteps + kThreads - 1 + 3));
  CHECK(c.hits + c.misses + c.late + c.failed_gets == gets.load());
  CHECK(c.misses == 0);  // every get() follows an ahead() that planned it
  checkBalanced(c);
}
