// The live gpsd source (io/gpsd_source.h) against a real gpsd fed by gpsfake replaying an NMEA log written
// here, on 127.0.0.1 and a free port. No sleeps: every wait is on the source's events, with a timeout.
#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <map>

#include "gpsfake.h"
#include "io/gpsd_source.h"
#include "io/poses/gpsd_json.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

void writeText(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary);
  out << s;
  REQUIRE_MESSAGE(out.good(), "cannot write " << p);
}

/// Events until `done` says so or timeout_s passes; fails the test naming what gpsfake printed on a timeout.
template <class Done>
std::vector<GpsdEvent> collect(GpsdSource& src, double timeout_s, Done done, const GpsFake* fake = nullptr) {
  std::vector<GpsdEvent> got;
  const auto t0 = std::chrono::steady_clock::now();
  while (true) {
    const double left =
        timeout_s - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (left <= 0) {
      FAIL_CHECK("timed out after " << timeout_s << " s waiting on " << src.describe() << " (" << got.size()
                                    << " events; last error: " << src.status().last_error
                                    << "); gpsfake said: " << (fake ? fake->output() : std::string("-")));
      return got;
    }
    auto e = src.next(left);
    if (!e) continue;
    got.push_back(std::move(*e));
    if (done(got.back())) return got;
  }
}

GpsdSourceOptions localOptions(int port) {
  GpsdSourceOptions o;
  o.host = "127.0.0.1";
  o.port = port;
  o.reconnect_min_s = 0.05;
  o.reconnect_max_s = 0.2;
  return o;
}

}  // namespace

TEST_CASE("gpsd url: gpsd://HOST:PORT, default port, errors name the text") {
  GpsdSourceOptions o = parseGpsdUrl("gpsd://127.0.0.1:2948");
  CHECK(o.host == "127.0.0.1");
  CHECK(o.port == 2948);
  o = parseGpsdUrl("gpsd://localhost");
  CHECK(o.host == "localhost");
  CHECK(o.port == 2947);
  o = parseGpsdUrl("10.0.0.2:3000");
  CHECK(o.port == 3000);
  CHECK(errorOf([] { parseGpsdUrl("gpsd://host:x1"); }).find("'gpsd://host:x1'") != std::string::npos);
  CHECK(errorOf([] { parseGpsdUrl("gpsd://:2947"); }).find("no host") != std::string::npos);
  CHECK(errorOf([] { parseGpsdUrl("gpsd://h:70000"); }).find("port") != std::string::npos);
}

TEST_CASE(
    "gpsd source: nothing listening -> failed attempts counted, no event, the error names the address") {
  const int port = freeTcpPort();
  GpsdSource src(localOptions(port));
  // Two attempts at least: the source keeps trying (its backoff is 0.05..0.2 s).
  const auto t0 = std::chrono::steady_clock::now();
  while (src.status().failed_attempts < 2 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5))
    CHECK_FALSE(src.next(0.1).has_value());
  const GpsdStatus st = src.status();
  CHECK(st.failed_attempts >= 2);
  CHECK_FALSE(st.connected);
  CHECK(st.connects == 0);
  CHECK(st.last_error.find("127.0.0.1:" + std::to_string(port)) != std::string::npos);
  CHECK(st.last_error.find("refused") != std::string::npos);
}

TEST_CASE("gpsd source: gpsfake's fixes match the NMEA log, no-fix periods are marked") {
  const fs::path dir = tempDir("gpsd_fixes");
  // A lead-in of kLead s without a fix (gpsd flushes the pty when it opens it and its packet sniffer needs a
  // few sentences to lock on: what comes before the client is connected and gpsd synchronised is lost), then
  // 20 s of fixes, 4 s without, 10 s of fixes (one epoch a second of log time). 10 s of lead-in (about 1 s of
  // wall time at gpsfake's cycle) lost the first two fixes once on a loaded machine (CI at -j2): 30 s.
  constexpr int kLead = 30;
  std::vector<NmeaEpoch> log;
  for (int s = 0; s < kLead; ++s) log.push_back({s, false});
  for (const auto& e : nmeaDrive(kLead, 20, 37.7749, -122.4194)) log.push_back(e);
  for (int s = kLead + 20; s < kLead + 24; ++s) log.push_back({s, false});
  auto second = nmeaDrive(kLead + 24, 10, 37.7749, -122.4194 + 0.01);
  log.insert(log.end(), second.begin(), second.end());
  writeText(dir / "drive.nmea", nmeaLog(log));
  std::map<long, NmeaEpoch> fix_at;  // by UTC second
  for (const auto& e : log)
    if (e.fix) fix_at[std::lround(nmeaEpochUtc(e))] = e;

  const int port = freeTcpPort();
  GpsdSource src(localOptions(port));
  GpsFake fake(dir / "drive.nmea", port, 0.05, dir / "gpsfake.log");
  const double last_t = nmeaEpochUtc(log.back());
  std::vector<GpsdEvent> ev = collect(
      src, 30.0, [&](const GpsdEvent& e) { return e.kind == GpsdEventKind::kFix && e.sample.t_s >= last_t; },
      &fake);

  int fixes = 0, connected = 0;
  std::map<long, int> seen;
  bool nofix_in_gap = false;
  double prev_fix_t = -1;
  for (const GpsdEvent& e : ev) {
    if (e.kind == GpsdEventKind::kConnected) ++connected;
    if (e.kind == GpsdEventKind::kNoFix) {
      CHECK(e.mode < 2);
      if (prev_fix_t >= nmeaEpochUtc({kLead + 19}) - 0.5 && prev_fix_t < nmeaEpochUtc({kLead + 24}))
        nofix_in_gap = true;
    }
    if (e.kind != GpsdEventKind::kFix) continue;
    ++fixes;
    const long t = std::lround(e.sample.t_s);
    CAPTURE(e.json);
    REQUIRE_MESSAGE(fix_at.count(t), "a fix at a time the log has no fix for: " << e.json);
    CHECK(std::abs(e.sample.t_s - static_cast<double>(t)) < 1e-6);
    const NmeaEpoch& want = fix_at[t];
    CHECK(std::abs(e.sample.lat_deg - want.lat_deg) < 2e-7);  // NMEA's 4 decimals of a minute
    CHECK(std::abs(e.sample.lon_deg - want.lon_deg) < 2e-7);
    REQUIRE(e.sample.speed_mps.has_value());
    CHECK(std::abs(*e.sample.speed_mps - want.speed_knots * 1852.0 / 3600.0) < 0.01);
    REQUIRE(e.sample.heading_deg.has_value());
    CHECK(std::abs(*e.sample.heading_deg - want.course_deg) < 1e-6);
    CHECK(e.mode >= 2);
    if (e.mode == 3) {  // GGA seen for the epoch (a first report from RMC alone is 2D, with no altitude)
      REQUIRE(e.sample.alt_m.has_value());
      CHECK(std::abs(*e.sample.alt_m - want.alt_m) < 1e-6);
      CHECK(e.sample.accuracy_m.has_value());  // gpsd's eph (HDOP-based): there is no GST sentence
    }
    if (!e.same_epoch) {
      CHECK(e.sample.t_s > prev_fix_t);
      ++seen[t];
    }
    prev_fix_t = e.sample.t_s;
    // The recorded line is a gpsd JSON log line: the log reader gives the same fix.
    auto again = gpsdTpvToSample(e.json);
    REQUIRE(again.has_value());
    CHECK(again->sample.lat_deg == e.sample.lat_deg);
  }
  CHECK(connected == 1);
  // Every fix of the log arrives, once, from the first one received on. The lead-in lets gpsd lock on
  // before the first fix, but on a loaded machine (CI, the suite at -j2) the first epoch can still go by
  // before its packet sniffer has synchronised: at most the first of the log's fixes may be missing.
  REQUIRE(!seen.empty());
  const long first_fix = std::lround(nmeaEpochUtc({kLead}));
  CHECK(seen.begin()->first <= first_fix + 1);
  CHECK(seen.size() + static_cast<std::size_t>(seen.begin()->first - first_fix) == fix_at.size());
  for (const auto& [t, n] : seen) CHECK(n == 1);
  for (long t = seen.begin()->first; t <= std::lround(last_t); ++t)
    if (fix_at.count(t)) CHECK_MESSAGE(seen.count(t), "no fix received for the log's epoch at " << t);
  CHECK(nofix_in_gap);
  const GpsdStatus st = src.status();
  CHECK(st.fixes == fixes);
  CHECK(st.no_fix_periods >= 1);
  CHECK(st.bad_lines == 0);
  CHECK_FALSE(st.in_no_fix);
  MESSAGE("gpsfake: " << fix_at.size() << " fix epochs fed, " << seen.size() << " received, " << st.no_fix
                      << " no-fix reports in " << st.no_fix_periods << " periods");
}

TEST_CASE("gpsd source: gpsd killed mid-stream and started again -> the source reconnects and goes on") {
  const fs::path dir = tempDir("gpsd_restart");
  writeText(dir / "a.nmea", nmeaLog(nmeaDrive(0, 300, 10.0, 20.0)));  // 15 s at 0.025 s a sentence
  // Another place, which tells them apart; 16 s of it: gpsd drops what the pty gives before a client watches,
  // and under ASan the source's reconnection came after a 1.6 s log had been played (CI of 14dfec2: "no data
  // for 5 s", then the 15 s timeout). The wait ends at the first fix from it.
  writeText(dir / "b.nmea", nmeaLog(nmeaDrive(400, 400, 30.0, 40.0)));
  const int port = freeTcpPort();
  GpsdSource src(localOptions(port));
  std::vector<GpsdEvent> ev;
  {
    GpsFake first(dir / "a.nmea", port, 0.025, dir / "gpsfake_a.log");
    int fixes = 0;
    ev = collect(
        src, 15.0, [&](const GpsdEvent& e) { return e.kind == GpsdEventKind::kFix && ++fixes >= 5; }, &first);
    CHECK(fixes >= 5);
    first.kill();  // gpsd goes away mid-stream
    auto down = collect(src, 10.0, [](const GpsdEvent& e) { return e.kind == GpsdEventKind::kDisconnected; });
    REQUIRE(!down.empty());
    CHECK(down.back().kind == GpsdEventKind::kDisconnected);
    CHECK_FALSE(down.back().detail.empty());
  }
  CHECK_FALSE(src.status().connected);
  GpsFake second(dir / "b.nmea", port, 0.02, dir / "gpsfake_b.log");
  bool reconnected = false;
  auto after = collect(
      src, 15.0,
      [&](const GpsdEvent& e) {
        if (e.kind == GpsdEventKind::kConnected) reconnected = true;
        return e.kind == GpsdEventKind::kFix && std::abs(e.sample.lat_deg - 30.0) < 1e-6;
      },
      &second);
  CHECK(reconnected);
  REQUIRE(!after.empty());
  CHECK(after.back().kind == GpsdEventKind::kFix);
  CHECK(std::abs(after.back().sample.lon_deg - 40.0) < 0.01);
  const GpsdStatus st = src.status();
  CHECK(st.connects >= 2);
  CHECK(st.connected);
  MESSAGE("reconnected after " << st.failed_attempts << " failed attempts");
}

TEST_CASE("gpsd clock map: fix times onto the steady clock by the shortest delivery delay") {
  GpsdClockMap m;
  CHECK_FALSE(m.ready());
  m.observe(1000.0, sToNs(5.30));  // delivered 0.30 s after... (offset 5.30 - 1000)
  m.observe(1001.0, sToNs(6.10));  // ... faster: 0.10 s
  m.observe(1002.0, sToNs(7.50));  // slower again: the offset stays
  REQUIRE(m.ready());
  CHECK(m.toSteadyNs(1003.0) == sToNs(8.10));
}
