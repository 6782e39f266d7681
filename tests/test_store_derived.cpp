// The derived-data cache of an imagery store: a view's features (keypoints and descriptors) and lane
// detection (masks, polylines, markings) are kept in the store under the view and the options that made
// them. A second replay against the same store loads them instead of recomputing (counted in summary.json
// "derived") and gives the same frames; a changed lane or matcher option recomputes that kind only.
#include <doctest/doctest.h>
#include <sqlite3.h>

#include <algorithm>
#include <opencv2/imgproc.hpp>

#include "io/imagery_store.h"
#include "pipeline/cached_views.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

json derivedOf(const fs::path& out) { return readJson(out / "summary.json")["derived"]; }

std::uint64_t n(const json& j, const char* k) { return j.at(k).get<std::uint64_t>(); }

}  // namespace

TEST_CASE("lane detection bytes: a round trip is exact, damaged bytes are refused") {
  LaneDetection d;
  d.marker_mask = cv::Mat::zeros(60, 80, CV_8U);
  cv::line(d.marker_mask, {10, 59}, {30, 20}, cv::Scalar(255), 3);
  d.edge_mask = cv::Mat::zeros(60, 80, CV_8U);
  cv::rectangle(d.edge_mask, {5, 5}, {20, 20}, cv::Scalar(255));
  d.class_mask = d.marker_mask / 255;
  d.lanes.push_back({{{10.25f, 59.5f}, {30.125f, 20.0f}}, "yellow", "dashed", false});
  RoadMarking m;
  m.cls = MarkingClass::kArrow;
  m.color = "white";
  m.box = cv::Rect(3, 4, 5, 6);
  m.contour = {{3, 4}, {8, 4}, {8, 10}};
  m.area_px = 17;
  d.markings.push_back(m);
  const std::string bytes = encodeLanes(d);
  LaneDetection back;
  std::string why;
  REQUIRE_MESSAGE(decodeLanes(bytes, &back, &why), why);
  CHECK(cv::countNonZero(back.marker_mask != d.marker_mask) == 0);
  CHECK(cv::countNonZero(back.edge_mask != d.edge_mask) == 0);
  CHECK(cv::countNonZero(back.class_mask != d.class_mask) == 0);
  REQUIRE(back.lanes.size() == 1);
  CHECK(back.lanes[0].points == d.lanes[0].points);
  CHECK(back.lanes[0].color == "yellow");
  CHECK(back.lanes[0].style == "dashed");
  CHECK_FALSE(back.lanes[0].extended);
  REQUIRE(back.markings.size() == 1);
  CHECK(back.markings[0].cls == MarkingClass::kArrow);
  CHECK(back.markings[0].box == m.box);
  CHECK(back.markings[0].contour == m.contour);
  CHECK(back.markings[0].area_px == 17);
  // Every truncation, and a flipped magic, is refused without a crash.
  for (std::size_t len = 0; len < bytes.size(); len += 7)
    CHECK_FALSE(decodeLanes(bytes.substr(0, len), &back, &why));
  std::string bad = bytes;
  bad[0] ^= 1;
  CHECK_FALSE(decodeLanes(bad, &back, &why));
  CHECK_FALSE(decodeLanes(bytes + "x", &back, &why));
  // The parameters key follows the options.
  LaneDetectorOptions a, b;
  b.min_component_px = a.min_component_px + 1;
  CHECK(laneParamsKey(a) == laneParamsKey(LaneDetectorOptions{}));
  CHECK(laneParamsKey(a) != laneParamsKey(b));
  FeatureMatcherOptions f, g;
  g.max_corners = f.max_corners + 1;
  CHECK(featureParamsKey(f) != featureParamsKey(g));
}

TEST_CASE("replay: a second run against the same store loads the derived data, a config change recomputes") {
  const Drive d = makeWornDrive("store-derived", 20);
  const fs::path root = d.dir.parent_path();
  const fs::path store = root / "db.sqlite";
  const RunResult imp = runSafedrive(shellJoin(
      {"db", "import", "--dir", (d.dir / "db").string(), "--out", store.string(), "--no-progress"}));
  REQUIRE_MESSAGE(imp.exit_code == 0, imp.output);

  auto replay = [&](const std::string& name, const std::vector<std::string>& sets) {
    std::vector<std::string> extra = {"--sequential"};
    for (const auto& s : sets) extra.insert(extra.end(), {"--set", s});
    std::vector<std::string> args = d.replayArgs(root / name, extra);
    const auto it = std::find(args.begin(), args.end(), "--db-dir");
    REQUIRE(it != args.end());
    *(it + 1) = store.string();
    const RunResult r = runSafedrive(shellJoin(args));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    return derivedOf(root / name);
  };

  // The first run computes (a view prepared twice, ahead on the I/O thread and on a late miss by the
  // scorer, is loaded the second time) and keeps one row per view and kind.
  const json d1 = replay("run1", {});
  CHECK(n(d1, "features_computed") > 0);
  CHECK(n(d1, "lanes_computed") > 0);
  CHECK(n(d1, "saved") == n(d1, "features_computed") + n(d1, "lanes_computed"));
  CHECK(n(d1, "save_failures") == 0);
  std::int64_t rows = 0;
  {
    ImageryStore s(store.string());
    rows = s.info().derived;
  }
  CHECK(rows > 0);
  CHECK(rows <= static_cast<std::int64_t>(n(d1, "saved")));

  // The same store again: nothing recomputed, the same frames.
  const json d2 = replay("run2", {});
  CHECK(n(d2, "features_computed") == 0);
  CHECK(n(d2, "lanes_computed") == 0);
  CHECK(n(d2, "features_loaded") > 0);
  CHECK(n(d2, "lanes_loaded") > 0);
  CHECK(ImageryStore(store.string()).info().derived == rows);
  const auto l1 = readJsonl(root / "run1" / "frames.jsonl"), l2 = readJsonl(root / "run2" / "frames.jsonl");
  REQUIRE(l1.size() == l2.size());
  int relocalized = 0;
  for (std::size_t i = 0; i < l1.size(); ++i) {
    CAPTURE(i);
    CHECK(withoutTimings(l1[i]) == withoutTimings(l2[i]));
    relocalized += l1[i].value("source", "") == "relocalized" ? 1 : 0;
  }
  CHECK(relocalized >= 8);  // the comparison covers aligned frames

  // A lane option changed: the lanes are made again (their rows replaced), the features are not.
  const json d3 = replay("run3", {"lanes.min_component_px=" +
                                  std::to_string(projectConfig("default").lanes.min_component_px + 1)});
  CHECK(n(d3, "lanes_computed") > 0);
  CHECK(n(d3, "features_computed") == 0);
  CHECK(n(d3, "features_loaded") > 0);
  // A matcher option changed: the features are made again.
  const json d4 = replay(
      "run4", {"matcher.max_corners=" + std::to_string(projectConfig("default").matcher.max_corners - 50)});
  CHECK(n(d4, "features_computed") > 0);
  {
    // Each view and kind has one row, made with the options of the last run that prepared it.
    ImageryStore s(store.string());
    const std::string fkey = featureParamsKey(
        loadConfig(configPath("default"), {"matcher.max_corners=" +
                                           std::to_string(projectConfig("default").matcher.max_corners - 50)})
            .matcher);
    int current = 0;
    sqlite3_stmt* st = nullptr;
    REQUIRE(sqlite3_prepare_v2(
                s.handle(),
                "SELECT params_key, COUNT(*) FROM derived WHERE kind LIKE 'features%' GROUP BY params_key",
                -1, &st, nullptr) == SQLITE_OK);
    int keys = 0;
    while (sqlite3_step(st) == SQLITE_ROW) {
      ++keys;
      if (reinterpret_cast<const char*>(sqlite3_column_text(st, 0)) == fkey)
        current = sqlite3_column_int(st, 1);
    }
    sqlite3_finalize(st);
    CHECK(current > 0);
    CHECK(keys <= 2);  // the new options' rows, and those of views run 4 did not prepare
  }
  MESSAGE("derived data, 20 frames: run 1 computed "
          << n(d1, "features_computed") << " features + " << n(d1, "lanes_computed") << " lanes in "
          << d1["compute_ms"] << " ms; run 2 loaded " << n(d2, "features_loaded") << " + "
          << n(d2, "lanes_loaded") << " in " << d2["load_ms"] << " ms");
  fs::remove_all(root);
}
