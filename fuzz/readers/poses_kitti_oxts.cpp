// KITTI raw oxts (timestamps.txt and one data/NNNNNNNNNN.txt per fix; src/io/poses/kitti_oxts.cpp):
// `replay --poses`. The fuzzer's bytes: timestamps.txt, then each data file after a line "---".
#include <optional>
#include <string>
#include <vector>

#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/kitti_oxts.h"

SD_FUZZ_READER(poses_kitti_oxts) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (true) {
    const std::size_t sep = data.find("\n---\n", start);
    parts.push_back(data.substr(start, sep == std::string::npos ? std::string::npos : sep - start));
    if (sep == std::string::npos) break;
    start = sep + 5;
  }
  std::vector<std::optional<std::string>> files;
  for (std::size_t i = 1; i < parts.size(); ++i)
    files.emplace_back(parts[i] == "MISSING" ? std::nullopt : std::optional<std::string>(parts[i]));
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readKittiOxtsTexts(parts[0], files, "fuzz/oxts", o); });
}
