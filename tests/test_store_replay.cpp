// `safedrive replay` against an imagery store imported from a database folder and against that folder
// itself: the same views, so the same frames.jsonl (apart from timings and the name of the view source).
#include <doctest/doctest.h>

#include <algorithm>

#include "io/imagery_store.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

TEST_CASE("replay: a store and the folder it was imported from give the same frames.jsonl") {
  // Under a sanitizer a drive of 12 frames (the same comparison, on fewer frames).
  const int n = fullOr(24, 12);
  const Drive d = makeWornDrive("store-replay", n);
  const fs::path root = d.dir.parent_path();
  const fs::path store = root / "db.sqlite";
  const RunResult imp = runSafedrive(shellJoin(
      {"db", "import", "--dir", (d.dir / "db").string(), "--out", store.string(), "--no-progress"}));
  REQUIRE_MESSAGE(imp.exit_code == 0, imp.output);
  REQUIRE(ImageryStore(store.string()).count() > 10);

  std::vector<std::vector<json>> runs;
  for (const std::string& db : {(d.dir / "db").string(), store.string()}) {
    const fs::path out = root / ("run" + std::to_string(runs.size()));
    std::vector<std::string> args = d.replayArgs(out);
    const auto it = std::find(args.begin(), args.end(), "--db-dir");
    REQUIRE(it != args.end());
    *(it + 1) = db;
    const RunResult r = runSafedrive(shellJoin(args));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    runs.push_back(readJsonl(out / "frames.jsonl"));
  }
  REQUIRE(runs[0].size() == static_cast<std::size_t>(n));
  REQUIRE(runs[1].size() == runs[0].size());
  // The candidate's name differs ("DIR/000004.jpg" against "STORE#5"): the store's view must be that file
  // (its source_key); every other field, the homography and the lanes included, must be equal.
  const ImageryStore st(store.string());
  int relocalized = 0, named = 0;
  for (std::size_t i = 0; i < runs[0].size(); ++i) {
    CAPTURE(i);
    json a = withoutTimings(runs[0][i]), b = withoutTimings(runs[1][i]);
    if (a.contains("candidate") && b.contains("candidate")) {
      const std::string fa = a["candidate"]["file"], fb = b["candidate"]["file"];
      const std::size_t hash = fb.rfind('#');
      REQUIRE(hash != std::string::npos);
      const auto v = st.get(std::stoll(fb.substr(hash + 1)), false);
      REQUIRE(v.has_value());
      CHECK(fs::path(fa).filename().string() == v->source_key);
      ++named;
      for (json* j : {&a, &b}) {
        (*j)["candidate"].erase("file");
        (*j)["candidate"].erase("key");
      }
    }
    CHECK(a == b);
    relocalized += runs[0][i].value("source", "") == "relocalized" ? 1 : 0;
  }
  CHECK(named >= n / 2);
  CHECK(relocalized >= n / 2);  // the comparison covers aligned frames, not only frames without a view
  MESSAGE("folder vs store: " << runs[0].size() << " frames compared, " << relocalized << " relocalized");
  fs::remove_all(root);
}
