#pragma once
// Reads the hand-made lane truth of real frames (tests/data/real_lanes/*.json, see its README.md).
#include <doctest/doctest.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "core/lane_metrics.h"

namespace sd::test {

/// The truth file of one source: per frame index (video) or per file name (image folder).
struct RealLaneTruth {
  std::string source;                          ///< path under ../shared/data
  std::map<std::string, PolylineTruth> items;  ///< key: frame index as text, or file name
};

inline RealLaneTruth loadRealLaneTruth(const std::string& json_name) {
  const std::string path = std::string(SAFEDRIVE_SOURCE_DIR) + "/tests/data/real_lanes/" + json_name;
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "missing hand-made truth " << path);
  const auto j = nlohmann::json::parse(in);
  RealLaneTruth t;
  t.source = j.at("source").get<std::string>();
  const cv::Size size(j.at("image_size")[0].get<int>(), j.at("image_size")[1].get<int>());
  for (const auto& f : j.at("frames")) {
    PolylineTruth p;
    p.size = size;
    p.horizon_y = j.at("horizon_y").get<double>();
    p.paint_width_px = f.value("paint_width_px", 0.0);
    for (const auto& l : f.at("lines")) {
      TruthPolyline tl;
      tl.color = l.at("color").get<std::string>();
      tl.style = l.at("style").get<std::string>();
      for (const auto& q : l.at("points")) tl.points.emplace_back(q[0].get<double>(), q[1].get<double>());
      p.lines.push_back(std::move(tl));
    }
    const std::string key =
        f.contains("frame") ? std::to_string(f["frame"].get<int>()) : f.at("file").get<std::string>();
    t.items.emplace(key, std::move(p));
  }
  return t;
}

}  // namespace sd::test
