#pragma once
// JSON shapes shared by the result files (result.json, frames.jsonl).
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>

#include "pipeline/relocalizer.h"

namespace sd {

nlohmann::json toJson(const cv::Matx33d& H);
nlohmann::json toJson(const std::vector<LanePolyline>& lanes);
nlohmann::json toJson(const GeoPose& p);
nlohmann::json toJson(const LaneFusionResult& f);
nlohmann::json toJson(const RelativePoseResult& p);
/// The alignment fields of result.json: candidate, H_feature, H_refined, inliers, ecc_*, lanes, timings_ms.
nlohmann::json alignmentJson(const AlignOutput& a);
/// Writes JSON to a file (pretty-printed); throws naming the file when it cannot be written.
void writeJsonFile(const std::string& path, const nlohmann::json& j);

}  // namespace sd
