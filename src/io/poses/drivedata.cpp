#include "io/poses/drivedata.h"

namespace sd {

using namespace poses_detail;

namespace {

std::vector<std::string> splitComma(const std::string& s) {
  std::vector<std::string> f;
  std::size_t start = 0;
  for (;;) {
    const auto c = s.find(',', start);
    f.push_back(trim(s.substr(start, c == std::string::npos ? std::string::npos : c - start)));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  return f;
}

}  // namespace

bool looksLikeDriveData(const std::string& head) {
  return head.find("Timestamp ||") != std::string::npos || head.find("Timestamp||") != std::string::npos;
}

PoseReadResult readDriveDataText(const std::string& text, const std::string& source,
                                 const PoseReadOptions& options) {
  Collector out("drivedata", source, options);
  const std::vector<std::string> lines = splitLines(text);
  bool header_seen = false, any_line = false;
  static const char* const kFields[] = {"timestamp", "latitude", "longitude", "bearing",
                                        "altitude",  "accuracy", "utc"};
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const auto line_no = static_cast<std::int64_t>(li + 1);
    std::string t = lines[li];
    for (std::size_t p; (p = t.find("LOCATION NULL")) != std::string::npos;) {
      out.noFix();
      t.erase(p, 13);
    }
    t = trim(t);
    if (t.empty()) continue;
    any_line = true;
    if (t.rfind("Timestamp", 0) == 0) {
      header_seen = true;
      continue;
    }
    const std::vector<std::string> f = splitComma(t);
    if (!header_seen && (f.size() < 3 || !parseNumber(f[0]))) continue;  // the date line
    try {
      if (f.size() != 7)
        throw PoseFormatError(where(source, line_no, "row") + ": " + std::to_string(f.size()) +
                              " fields, a location row has 7");
      auto num = [&](std::size_t i, bool na_ok) -> std::optional<double> {
        if (na_ok && (f[i] == "NA" || f[i].empty())) return std::nullopt;
        const auto v = parseNumber(f[i]);
        if (!v)
          throw PoseFormatError(where(source, line_no, kFields[i]) + ": '" + f[i] + "' is not a number");
        return v;
      };
      PoseSample s;
      s.t_s = *num(0, false) / 1000.0;
      s.lat_deg = *num(1, false);
      s.lon_deg = *num(2, false);
      s.heading_deg = num(3, true);
      if (s.heading_deg && (*s.heading_deg < 0 || *s.heading_deg > 360))
        throw PoseFormatError(where(source, line_no, "bearing") + ": '" + f[3] + "' outside [0, 360]");
      s.alt_m = num(4, true);
      s.accuracy_m = num(5, true);
      if (s.accuracy_m && *s.accuracy_m < 0)
        throw PoseFormatError(where(source, line_no, "accuracy") + ": must not be negative");
      num(6, true);
      out.add(s, where(source, line_no, "timestamp"), where(source, line_no, "latitude"),
              where(source, line_no, "longitude"));
    } catch (const PoseFormatError& e) {
      out.bad(e.what());
    }
  }
  if (!any_line) throw PoseFormatError(source + ": empty file");
  return out.finish();
}

PoseReadResult readDriveDataFile(const std::string& path, const PoseReadOptions& options) {
  return readDriveDataText(readFile(path), path, options);
}

}  // namespace sd
