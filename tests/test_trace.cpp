// Chrome trace-event writer: concurrent threads, nesting, counters, the cap, and the cost when disabled.
// Concurrent: run it under ThreadSanitizer too (label "tsan").
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <latch>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/trace.h"
#include "test_support.h"

using namespace sd;
using nlohmann::json;

namespace {

Nanos ns(const json& micros) { return static_cast<Nanos>(std::llround(micros.get<double>() * 1000.0)); }

}  // namespace

TEST_CASE("trace: disabled records nothing and costs about nothing") {
  Trace tr;
  CHECK_FALSE(tr.enabled());
  for (int i = 0; i < 100; ++i) {
    TraceScope s("x", "stage", tr);
    s.arg("i", i);
    CHECK_FALSE(s.active());
  }
  tr.counter("q", {{"a", 1}});
  tr.instant("drop", "frame");
  CHECK(tr.eventCount() == 0);

  double best_ns = 1e9;
  const int kN = 1'000'000;
  for (int rep = 0; rep < 5; ++rep) {
    const Nanos t0 = steadyNowNs();
    for (int i = 0; i < kN; ++i) {
      TraceScope s("x", "stage", tr);
    }
    best_ns = std::min(best_ns, static_cast<double>(steadyNowNs() - t0) / kN);
  }
  double enabled_ns = 1e9;
  for (int rep = 0; rep < 5; ++rep) {
    tr.enable();
    const int kM = 20000;
    const Nanos t0 = steadyNowNs();
    for (int i = 0; i < kM; ++i) {
      TraceScope s("x", "stage", tr);
    }
    enabled_ns = std::min(enabled_ns, static_cast<double>(steadyNowNs() - t0) / kM);
  }
  MESSAGE("TraceScope: " << best_ns << " ns disabled, " << enabled_ns << " ns enabled (per scope)");
  // A time, asserted in the Release build only: under AddressSanitizer every access is instrumented (101.7 ns
  // measured once on a fresh-clone CI run, against a few ns in Release).
  if (test::kAssertStatistics) CHECK(best_ns < 100.0);
  CHECK(tr.eventCount() == 20000);
}

TEST_CASE("trace: threads on their own tracks, nesting, counters, instants, valid Chrome JSON") {
  Trace tr;
  tr.nameThread("main");  // named before enabling: still written
  tr.enable();
  const int kThreads = 4, kFrames = 50;
  std::latch start(kThreads);
  std::vector<std::thread> threads;
  for (int k = 0; k < kThreads; ++k) {
    threads.emplace_back([&, k] {
      tr.nameThread("worker-" + std::to_string(k));
      start.arrive_and_wait();  // all threads record at the same time
      for (int i = 0; i < kFrames; ++i) {
        TraceScope frame("frame", "stage", tr);
        frame.arg("i", i).arg("thread", k);
        { TraceScope score("score", "stage", tr); }
        { TraceScope ecc("ecc", "stage", tr); }
        tr.counter("queue_depth", {{"worker-" + std::to_string(k), i}});
      }
      tr.instant("drop \"stale\"", "frame", {{"seq", k}});
    });
  }
  for (auto& t : threads) t.join();
  { TraceScope s("main scope", "run", tr); }
  const Nanos t1 = steadyNowNs();
  tr.complete("fetch 44.9745647,-93.27 ü", "io", t1 - 1000, t1, 42);

  const json j = json::parse(tr.dump());  // throws (fails the test) on invalid JSON
  REQUIRE(j.is_object());
  CHECK(j["displayTimeUnit"] == "ms");
  CHECK(j["otherData"]["dropped_events"] == 0);
  const json& ev = j["traceEvents"];
  REQUIRE(ev.is_array());

  std::map<int, std::string> names;
  std::map<std::string, int> by_ph;
  std::map<int, std::vector<const json*>> xs;  // tid -> complete events
  for (const auto& e : ev) {
    REQUIRE(e.contains("ph"));
    REQUIRE(e.contains("pid"));
    REQUIRE(e.contains("tid"));
    const std::string ph = e["ph"];
    ++by_ph[ph];
    if (ph == "M" && e["name"] == "thread_name") names[e["tid"].get<int>()] = e["args"]["name"];
    if (ph == "X") {
      REQUIRE(e["ts"].is_number());
      REQUIRE(e["dur"].is_number());
      REQUIRE(e["ts"].get<double>() >= 0.0);
      REQUIRE(e["dur"].get<double>() >= 0.0);
      REQUIRE(e["name"].is_string());
      REQUIRE(e["cat"].is_string());
      xs[e["tid"].get<int>()].push_back(&e);
    }
    if (ph == "C") REQUIRE(e["args"].is_object());
  }
  CHECK(names.size() == kThreads + 1);
  CHECK(by_ph["X"] == kThreads * kFrames * 3 + 2);
  CHECK(by_ph["C"] == kThreads * kFrames);
  CHECK(by_ph["i"] == kThreads);

  // Every worker track holds its own frames, and every score/ecc event lies inside a frame event.
  int tracks = 0;
  for (const auto& [tid, list] : xs) {
    if (!names.count(tid) || names[tid].rfind("worker-", 0) != 0) continue;
    ++tracks;
    std::vector<std::pair<Nanos, Nanos>> frames;
    for (const json* e : list) {
      if ((*e)["name"] == "frame") {
        frames.emplace_back(ns((*e)["ts"]), ns((*e)["ts"]) + ns((*e)["dur"]));
        CHECK((*e)["args"]["thread"] == std::stoi(names[tid].substr(7)));
      }
    }
    CHECK(frames.size() == kFrames);
    int nested = 0;
    for (const json* e : list) {
      if ((*e)["name"] == "frame") continue;
      const Nanos b = ns((*e)["ts"]), en = b + ns((*e)["dur"]);
      nested +=
          std::any_of(frames.begin(), frames.end(), [&](auto f) { return f.first <= b && en <= f.second; });
    }
    CHECK(nested == 2 * kFrames);
  }
  CHECK(tracks == kThreads);
  // A non-object argument is wrapped; special characters survive. (Metadata events have no "cat": operator[]
  // on a const json with a missing key is undefined behaviour, hence value().)
  const auto fetch =
      std::find_if(ev.begin(), ev.end(), [](const json& e) { return e.value("cat", std::string()) == "io"; });
  REQUIRE(fetch != ev.end());
  CHECK((*fetch)["args"]["value"] == 42);
  CHECK((*fetch)["name"] == "fetch 44.9745647,-93.27 ü");
  CHECK(ns((*fetch)["dur"]) == 1000);
}

TEST_CASE("trace: cap, scopes across enable/disable, write() and its errors") {
  Trace tr;
  {
    TraceScope early("early", "stage", tr);  // began while disabled: not recorded even if enabled meanwhile
    tr.enable(10);
  }
  CHECK(tr.eventCount() == 0);
  for (int i = 0; i < 25; ++i) tr.instant("e", "c");
  CHECK(tr.eventCount() == 10);
  CHECK(tr.droppedCount() == 15);
  {
    TraceScope late("late", "stage", tr);
    tr.disable();
  }
  CHECK(tr.eventCount() == 10);

  const auto dir = test::tempDir("trace");
  const std::string path = (dir / "trace.json").string();
  tr.write(path);
  std::ifstream in(path);
  const json j = json::parse(in);
  CHECK(j["otherData"]["dropped_events"] == 15);
  CHECK(j["traceEvents"].size() == 11);  // process_name + 10
  const std::string bad = (dir / "missing" / "trace.json").string();
  std::string err;
  try {
    tr.write(bad);
  } catch (const std::exception& e) {
    err = e.what();
  }
  CHECK(err.find(bad) == 0);

  tr.enable(10);  // re-enabling starts a new trace
  CHECK(tr.eventCount() == 0);
  CHECK(tr.droppedCount() == 0);
}
