#include "io/poses/kitti_oxts.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/units.h"

namespace sd {

using namespace poses_detail;
namespace fs = std::filesystem;

namespace {
const char* const kNames[30] = {"lat",          "lon",     "alt",     "roll",    "pitch",   "yaw",
                                "vn",           "ve",      "vf",      "vl",      "vu",      "ax",
                                "ay",           "az",      "af",      "al",      "au",      "wx",
                                "wy",           "wz",      "wf",      "wl",      "wu",      "pos_accuracy",
                                "vel_accuracy", "navstat", "numsats", "posmode", "velmode", "orimode"};

std::string dataName(std::size_t i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%010zu.txt", i);
  return buf;
}

}  // namespace

std::string kittiOxtsDir(const std::string& path) {
  std::error_code ec;
  const fs::path p(path);
  if (fs::is_regular_file(p / "timestamps.txt", ec) && fs::is_directory(p / "data", ec)) return p.string();
  if (fs::is_regular_file(p / "oxts" / "timestamps.txt", ec) && fs::is_directory(p / "oxts" / "data", ec))
    return (p / "oxts").string();
  return {};
}

PoseReadResult readKittiOxtsTexts(const std::string& timestamps_text,
                                  const std::vector<std::optional<std::string>>& data, const std::string& dir,
                                  const PoseReadOptions& options) {
  Collector out("kitti", dir, options);
  const std::string ts_file = (fs::path(dir) / "timestamps.txt").string();
  const std::vector<std::string> lines = splitLines(timestamps_text);
  std::size_t index = 0;
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const auto line_no = static_cast<std::int64_t>(li + 1);
    const std::string t = trim(lines[li]);
    if (t.empty()) continue;
    const std::size_t i = index++;
    const std::string file = (fs::path(dir) / "data" / dataName(i)).string();
    try {
      const auto when = parseIsoTime(t);
      if (!when)
        throw PoseFormatError(where(ts_file, line_no, "timestamp") + ": '" + t +
                              "' is not YYYY-MM-DD HH:MM:SS.nnnnnnnnn");
      if (i >= data.size() || !data[i])
        throw PoseFormatError(file + ": missing (timestamps.txt line " + std::to_string(line_no) + ")");
      std::istringstream in(*data[i]);
      std::vector<double> v;
      std::string tok;
      while (in >> tok) {
        const auto n = parseNumber(tok);
        if (!n) {
          const std::string field = v.size() < 30 ? kNames[v.size()] : "extra";
          throw PoseFormatError(where(file, 1, field) + ": '" + tok + "' is not a number");
        }
        v.push_back(*n);
      }
      if (v.size() != 30)
        throw PoseFormatError(where(file, 1, v.size() < 30 ? kNames[v.size()] : "extra") + ": " +
                              std::to_string(v.size()) + " values, an oxts line has 30");
      PoseSample s;
      s.t_s = *when;
      s.lat_deg = v[0];
      s.lon_deg = v[1];
      s.alt_m = v[2];
      if (!(std::abs(v[4]) <= M_PI / 2))
        throw PoseFormatError(where(file, 1, "pitch") + ": outside [-pi/2, pi/2]");
      s.roll_deg = v[3] * kRadToDeg;
      s.pitch_deg = -v[4] * kRadToDeg;
      s.heading_deg = 90.0 - v[5] * kRadToDeg;
      s.speed_mps = std::hypot(v[6], v[7]);
      if (v[23] < 0) throw PoseFormatError(where(file, 1, "pos_accuracy") + ": must not be negative");
      s.accuracy_m = v[23];
      out.add(s, where(ts_file, line_no, "timestamp"), where(file, 1, "lat"), where(file, 1, "lon"));
    } catch (const PoseFormatError& e) {
      out.bad(e.what());
    }
  }
  if (index == 0) throw PoseFormatError(ts_file + ": empty (no timestamps)");
  return out.finish();
}

PoseReadResult readKittiOxtsDir(const std::string& path, const PoseReadOptions& options) {
  const std::string dir = kittiOxtsDir(path);
  if (dir.empty())
    throw PoseFormatError(path +
                          ": not a KITTI oxts directory (no timestamps.txt and data/ in it or in oxts/)");
  const std::string ts = readFile((fs::path(dir) / "timestamps.txt").string());
  std::size_t n = 0;
  for (const auto& l : splitLines(ts))
    if (!trim(l).empty()) ++n;
  std::vector<std::optional<std::string>> data(n);
  for (std::size_t i = 0; i < n; ++i) {
    const fs::path f = fs::path(dir) / "data" / dataName(i);
    std::error_code ec;
    if (fs::is_regular_file(f, ec)) data[i] = readFile(f.string());
  }
  return readKittiOxtsTexts(ts, data, dir, options);
}

}  // namespace sd
