// Latency statistics, LatestSlot, the JSONL writer and tools/plot_latency.py.
// Concurrent: run it under ThreadSanitizer too (label "tsan").
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <latch>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <thread>

#include "core/latency_stats.h"
#include "core/latest_slot.h"
#include "io/jsonl_writer.h"
#include "test_support.h"

using namespace sd;
using nlohmann::json;
namespace fs = std::filesystem;

#if defined(__SANITIZE_THREAD__)
// cv::imread registers OpenCV's GDAL decoder, whose start-up takes two GDAL mutexes in both orders on the
// main thread; ThreadSanitizer reports that as a potential deadlock inside libgdal. Not ours, and one thread.
extern "C" const char* __tsan_default_suppressions() { return "deadlock:libgdal.so\n"; }
#endif

namespace {

std::vector<std::string> readLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  std::string l;
  while (std::getline(in, l)) lines.push_back(l);
  return lines;
}

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The first interpreter that has matplotlib: $SAFEDRIVE_PYTHON, python3 on PATH, then Debian's.
std::string pythonWithMatplotlib() {
  std::vector<std::string> candidates;
  if (const char* env = std::getenv("SAFEDRIVE_PYTHON")) candidates.emplace_back(env);
  candidates.emplace_back("python3");
  candidates.emplace_back("/usr/bin/python3");
  for (const auto& py : candidates) {
    if (std::system(("'" + py + "' -c 'import matplotlib' >/dev/null 2>&1").c_str()) == 0) return py;
  }
  return {};
}

}  // namespace

TEST_CASE("latency stats: nearest-rank percentiles on known samples") {
  LatencyStats st;
  for (int i = 100; i >= 1; --i) st.record("score", i);  // order of arrival does not matter
  for (int i = 1; i <= 10; ++i) st.record("ecc", i);
  st.recordNs("render", msToNs(2.5));
  const auto s = st.summary();
  REQUIRE(s.size() == 3);
  CHECK(s[0].stage == "score");  // first-recorded order
  CHECK(s[0].count == 100);
  CHECK(s[0].mean_ms == doctest::Approx(50.5));
  CHECK(s[0].p50_ms == 50.0);
  CHECK(s[0].p95_ms == 95.0);
  CHECK(s[0].p99_ms == 99.0);
  CHECK(s[0].max_ms == 100.0);
  CHECK(s[1].stage == "ecc");
  CHECK(s[1].p50_ms == 5.0);
  CHECK(s[1].p95_ms == 10.0);  // rank ceil(9.5) = 10
  CHECK(s[1].p99_ms == 10.0);
  CHECK(s[2].p50_ms == doctest::Approx(2.5));
  CHECK(LatencyStats::percentile({}, 50) == 0.0);
  CHECK(LatencyStats::percentile({3, 1, 2}, 0) == 1.0);
  CHECK(LatencyStats::percentile({3, 1, 2}, 100) == 3.0);
}

TEST_CASE("latency stats: concurrent records and drops are exact, table and JSON") {
  LatencyStats st;
  const int kThreads = 4, kN = 5000;
  std::latch start(kThreads);
  std::vector<std::thread> ts;
  for (int k = 0; k < kThreads; ++k) {
    ts.emplace_back([&, k] {
      start.arrive_and_wait();
      for (int i = 0; i < kN; ++i) {
        st.record("capture", 1.0);
        st.record(k % 2 ? "score" : "ecc", static_cast<double>(k));
        if (i % 10 == 0) st.drop("stale");
        { ScopedLatency l(st, "scoped"); }
        if (i == 0) (void)st.summary();  // readers while writers run
      }
      st.drop("gate_full", 3);
    });
  }
  for (auto& t : ts) t.join();
  const auto s = st.summary();
  std::map<std::string, StageLatency> by;
  for (const auto& x : s) by[x.stage] = x;
  CHECK(by["capture"].count == kThreads * kN);
  CHECK(by["score"].count == 2 * kN);
  CHECK(by["ecc"].count == 2 * kN);
  CHECK(by["score"].mean_ms == doctest::Approx(2.0));  // threads 1 and 3
  CHECK(by["scoped"].count == kThreads * kN);
  CHECK(st.dropCount("stale") == kThreads * kN / 10);
  CHECK(st.dropCount("gate_full") == 3 * kThreads);
  CHECK(st.dropCount("none") == 0);

  const std::string table = st.table();
  MESSAGE("\n" << table);
  CHECK(table.find("stage") == 0);
  CHECK(table.find("capture") != std::string::npos);
  CHECK(table.find("gate_full") != std::string::npos);
  const json j = json::parse(st.json().dump());
  CHECK(j["stages"]["capture"]["count"] == kThreads * kN);
  CHECK(j["stages"]["capture"]["p99_ms"] == 1.0);
  CHECK(j["drops"]["stale"] == kThreads * kN / 10);
  st.clear();
  CHECK(st.summary().empty());
  CHECK(st.drops().empty());
}

TEST_CASE(
    "latency stats: a long run keeps bounded memory, and its percentiles stay within 0.5 % of the exact "
    "ones") {
  // A million samples (about 9 hours of frames at 30 fps): log-normal around 20 ms with a tail of spikes,
  // compared with the exact nearest-rank percentiles of the same samples.
  LatencyStats st;
  std::mt19937 rng(7);
  std::lognormal_distribution<double> body(std::log(20.0), 0.6);
  std::exponential_distribution<double> spike(1.0 / 300.0);
  std::uniform_real_distribution<double> u(0, 1);
  const int kN = 1'000'000;
  std::vector<double> exact;
  exact.reserve(kN);
  double sum = 0;
  for (int i = 0; i < kN; ++i) {
    const double ms = u(rng) < 0.02 ? 50 + spike(rng) : body(rng);
    exact.push_back(ms);
    sum += ms;
    st.record("end_to_end", ms);
    st.record("small", i % 100 + 1);  // integers 1..100, many ties
  }
  // Every sample kept would be 2 * 8 MB; the histograms hold a few tens of KiB.
  MESSAGE("memory for 2 x " << kN << " samples: " << st.memoryBytes() << " bytes");
  CHECK(st.memoryBytes() <= 2 * 32 * 1024);
  const auto s = st.summary();
  REQUIRE(s.size() == 2);
  CHECK(s[0].count == kN);
  CHECK(s[0].mean_ms == doctest::Approx(sum / kN).epsilon(1e-9));
  CHECK(s[0].max_ms == *std::max_element(exact.begin(), exact.end()));
  const double tol = LatencyHistogram::kRelativeError * (1 + 1e-9);
  for (const auto& [p, got] :
       std::vector<std::pair<double, double>>{{50, s[0].p50_ms}, {95, s[0].p95_ms}, {99, s[0].p99_ms}}) {
    const double want = LatencyStats::percentile(exact, p);
    CAPTURE(p);
    CAPTURE(want);
    CAPTURE(got);
    CHECK(std::abs(got - want) <= tol * want);
  }
  for (double p : {50.0, 95.0, 99.0}) {  // ties: 1..100, exact percentile p
    CAPTURE(p);
    const double got = p == 50 ? s[1].p50_ms : p == 95 ? s[1].p95_ms : s[1].p99_ms;
    CHECK(std::abs(got - p) <= tol * p);
  }
  CHECK(s[1].max_ms == 100.0);

  // Every value the histogram can hold is reported within the stated accuracy, bucket edges included.
  for (double v = LatencyHistogram::kMinMs; v < 1e6; v *= 1.0007) {
    const double r = LatencyHistogram::representative(LatencyHistogram::bucketOf(v));
    CAPTURE(v);
    REQUIRE(std::abs(r - v) <= tol * v);
  }
  CHECK(LatencyHistogram::representative(LatencyHistogram::bucketOf(0.0)) <= LatencyHistogram::kMinMs);

  // Below the cap percentiles are exact; a stage of zeros stays 0 after the switch (clamped to the range).
  LatencyHistogram zeros;
  for (std::size_t i = 0; i <= LatencyHistogram::kExactCap; ++i) zeros.add(0.0);
  CHECK(zeros.approximate());
  CHECK(zeros.percentile(50) == 0.0);
  CHECK(zeros.percentile(100) == 0.0);
}

TEST_CASE("latest slot: newest wins, versions, never a torn value") {
  struct Pair {
    int a, b;
  };
  using P = std::shared_ptr<const Pair>;
  LatestSlot<P> slot;
  CHECK(slot.empty());
  CHECK_FALSE(slot.get().has_value());
  std::uint64_t seen = 0;
  CHECK_FALSE(slot.getIfNewer(seen).has_value());
  CHECK(slot.put(std::make_shared<Pair>(Pair{1, 2})) == 1);
  CHECK(slot.getIfNewer(seen).has_value());
  CHECK(seen == 1);
  CHECK_FALSE(slot.getIfNewer(seen).has_value());  // nothing newer

  const int kWriters = 2, kPuts = 20000;
  std::atomic<bool> done{false};
  std::atomic<int> bad{0}, reads{0};
  std::latch start(kWriters + 2);
  std::vector<std::thread> ts;
  for (int w = 0; w < kWriters; ++w) {
    ts.emplace_back([&, w] {
      start.arrive_and_wait();
      for (int i = 0; i < kPuts; ++i)
        slot.put(std::make_shared<Pair>(Pair{w * kPuts + i, 2 * (w * kPuts + i)}));
    });
  }
  for (int r = 0; r < 2; ++r) {
    ts.emplace_back([&] {
      start.arrive_and_wait();
      std::uint64_t my_seen = 0, last = 0;
      while (!done.load()) {
        if (auto v = slot.getIfNewer(my_seen)) {
          if ((*v)->b != 2 * (*v)->a) ++bad;
          if (my_seen <= last) ++bad;  // versions only grow
          last = my_seen;
          ++reads;
        }
      }
    });
  }
  for (int w = 0; w < kWriters; ++w) ts[static_cast<std::size_t>(w)].join();
  done = true;
  for (std::size_t i = kWriters; i < ts.size(); ++i) ts[i].join();
  CHECK(bad == 0);
  CHECK(reads > 0);
  CHECK(slot.version() == 1 + kWriters * kPuts);
  auto last = slot.take();
  REQUIRE(last.has_value());
  CHECK((*last)->b == 2 * (*last)->a);
  CHECK(slot.empty());
  CHECK(slot.version() == 1 + kWriters * kPuts);
}

TEST_CASE("jsonl writer: every written line survives a kill of the process") {
  const auto dir = test::tempDir("jsonl");
  const std::string path = (dir / "frames.jsonl").string();
  const int kLines = 200;
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    JsonlWriter w(path);
    for (int i = 0; i < kLines; ++i) w.write({{"frame", i}, {"t_s", i * 0.04}, {"source", "none"}});
    ::raise(SIGKILL);  // no destructor, no flush at exit: only what reached the kernel remains
    ::_exit(0);
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFSIGNALED(status));
  CHECK(WTERMSIG(status) == SIGKILL);
  const auto lines = readLines(path);
  REQUIRE(lines.size() == kLines);
  for (int i = 0; i < kLines; ++i) CHECK(json::parse(lines[static_cast<std::size_t>(i)])["frame"] == i);
}

TEST_CASE("jsonl writer: concurrent writers give whole lines, bad UTF-8 and NaN, errors name the file") {
  const auto dir = test::tempDir("jsonl-mt");
  const std::string path = (dir / "frames.jsonl").string();
  {
    JsonlWriter w(path);
    const int kThreads = 4, kN = 500;
    std::latch start(kThreads);
    std::vector<std::thread> ts;
    for (int k = 0; k < kThreads; ++k) {
      ts.emplace_back([&, k] {
        start.arrive_and_wait();
        for (int i = 0; i < kN; ++i) REQUIRE(w.write({{"k", k}, {"i", i}, {"pad", std::string(100, 'x')}}));
      });
    }
    for (auto& t : ts) t.join();
    CHECK(w.lines() == kThreads * kN);
    CHECK(w.write({{"bad", std::string("\xff\xfe")}, {"nan", std::nan("")}}));
    CHECK(w.error() == "");
  }
  const auto lines = readLines(path);
  REQUIRE(lines.size() == 2001);
  std::map<int, int> per_thread;
  for (std::size_t i = 0; i + 1 < lines.size(); ++i) ++per_thread[json::parse(lines[i])["k"].get<int>()];
  for (int k = 0; k < 4; ++k) CHECK(per_thread[k] == 500);
  const json last = json::parse(lines.back());
  CHECK(last["nan"].is_null());
  CHECK(last["bad"].is_string());
  {
    JsonlWriter append(path, true);
    append.write({{"appended", true}});
  }
  CHECK(readLines(path).size() == 2002);

  const std::string bad = (dir / "nope" / "x.jsonl").string();
  std::string err;
  try {
    JsonlWriter w(bad);
  } catch (const std::exception& e) {
    err = e.what();
  }
  CHECK(err.find(bad) == 0);
}

TEST_CASE("plot_latency.py: latency-over-time and histogram PNGs from a frames.jsonl") {
  const std::string py = pythonWithMatplotlib();
  REQUIRE_MESSAGE(!py.empty(), "no python3 with matplotlib (set SAFEDRIVE_PYTHON)");
  const std::string script = std::string(SAFEDRIVE_SOURCE_DIR) + "/tools/plot_latency.py";
  const auto dir = test::tempDir("plot");
  const std::string jsonl = (dir / "frames.jsonl").string();
  {
    JsonlWriter w(jsonl);
    for (int i = 0; i < 300; ++i) {
      json lat = {
          {"capture", 1.0 + 0.1 * (i % 7)}, {"score", 30.0 + (i % 25)}, {"ecc", i % 50 == 0 ? 80.0 : 12.0}};
      if (i % 9 == 0) lat["ecc"] = nullptr;  // a skipped stage leaves a hole
      w.write({{"frame", i}, {"t_s", i / 25.0}, {"latency_ms", lat}});
      if (i % 100 == 0) w.write({{"note", "a line without latency"}});
    }
  }
  const fs::path out = dir / "plots";
  const std::string log = (dir / "log.txt").string();
  const int rc = std::system(
      ("'" + py + "' '" + script + "' '" + jsonl + "' --out-dir '" + out.string() + "' >'" + log + "' 2>&1")
          .c_str());
  INFO(readText(log));
  REQUIRE(rc == 0);
  for (const char* name : {"latency_over_time.png", "latency_hist.png"}) {
    const fs::path png = out / name;
    REQUIRE(fs::exists(png));
    CHECK(readText(png).substr(0, 8) == "\x89PNG\r\n\x1a\n");
    const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
    REQUIRE_FALSE(img.empty());
    CHECK(img.cols >= 600);
    CHECK(img.rows >= 250);
    double lo = 0, hi = 0;
    cv::minMaxLoc(img.reshape(1), &lo, &hi);
    CHECK(hi - lo > 100);  // something is drawn, not a blank canvas
  }
  CHECK(readText(log).find("score") != std::string::npos);

  // A malformed line: non-zero exit and a message naming file:line.
  std::ofstream(jsonl, std::ios::app) << "{\"t_s\": 1.0, \"latency_ms\": {\"a\": 1}\n";
  const int bad = std::system(
      ("'" + py + "' '" + script + "' '" + jsonl + "' --out-dir '" + out.string() + "' >'" + log + "' 2>&1")
          .c_str());
  CHECK(bad != 0);
  CHECK(readText(log).find(jsonl + ":304:") != std::string::npos);
}
