#include "io/poses/pose_reader.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/geodesy.h"

namespace sd {

std::string PoseReadResult::summary() const {
  std::string s = std::to_string(poses.samples.size()) + " fixes (format " + format + ")";
  if (!imu.samples.empty()) s += ", " + std::to_string(imu.samples.size()) + " orientation samples";
  s += ", " + std::to_string(bad_lines) + " bad lines skipped, " + std::to_string(no_fix) + " without a fix";
  return s;
}

BadLinePolicy parseBadLinePolicy(const std::string& name) {
  if (name == "stop") return BadLinePolicy::kStop;
  if (name == "skip") return BadLinePolicy::kSkip;
  throw std::invalid_argument("bad-line policy '" + name + "' is neither 'stop' nor 'skip'");
}

namespace poses_detail {

std::string where(const std::string& source, std::int64_t line, const std::string& field) {
  return source + ":" + std::to_string(line) + " (" + field + ")";
}

Collector::Collector(std::string format, std::string source, const PoseReadOptions& options) : opt_(options) {
  r_.format = std::move(format);
  r_.poses.source = source;
  r_.imu.source = std::move(source);
}

void Collector::bad(const std::string& message) {
  if (opt_.bad_lines == BadLinePolicy::kStop) throw PoseFormatError(message);
  ++r_.bad_lines;
  if (r_.bad_messages.size() < opt_.keep_messages) r_.bad_messages.push_back(message);
}

bool Collector::add(PoseSample s, const std::string& where_time, const std::string& where_lat,
                    const std::string& where_lon) {
  char buf[160];
  if (!std::isfinite(s.t_s)) {
    bad(where_time + ": time is not a number");
    return false;
  }
  if (!r_.poses.samples.empty() && !(s.t_s > r_.poses.samples.back().t_s)) {
    std::snprintf(buf, sizeof buf, ": time %.6f does not increase (previous fix %.6f)", s.t_s,
                  r_.poses.samples.back().t_s);
    bad(where_time + buf);
    return false;
  }
  if (!(std::abs(s.lat_deg) <= 90.0)) {
    std::snprintf(buf, sizeof buf, ": latitude %.9g outside [-90, 90]", s.lat_deg);
    bad(where_lat + buf);
    return false;
  }
  if (!(std::abs(s.lon_deg) <= 180.0)) {
    std::snprintf(buf, sizeof buf, ": longitude %.9g outside [-180, 180]", s.lon_deg);
    bad(where_lon + buf);
    return false;
  }
  if (s.heading_deg) s.heading_deg = wrap360(*s.heading_deg);
  r_.poses.samples.push_back(s);
  return true;
}

PoseReadResult Collector::finish() {
  if (r_.poses.samples.empty()) {
    std::string why = r_.poses.source + ": no usable fix (" + r_.format + ")";
    if (r_.bad_lines > 0) why += ", " + std::to_string(r_.bad_lines) + " bad lines skipped";
    if (r_.no_fix > 0) why += ", " + std::to_string(r_.no_fix) + " without a fix";
    if (!r_.bad_messages.empty()) why += "; first: " + r_.bad_messages.front();
    throw PoseFormatError(why);
  }
  return std::move(r_);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw PoseFormatError(path + ": cannot open");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw PoseFormatError(path + ": read failed");
  return ss.str();
}

std::vector<std::string> splitLines(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t nl = text.find('\n', start);
    if (nl == std::string::npos) nl = text.size();
    std::string line = text.substr(start, nl - start);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(std::move(line));
    start = nl + 1;
  }
  return lines;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::optional<double> parseNumber(const std::string& text) {
  const std::string t = trim(text);
  if (t.empty()) return std::nullopt;
  // strtod accepts "inf", "nan" and hex: only plain decimal numbers are numbers here.
  for (char c : t) {
    if (!(std::isdigit(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '+' || c == 'e' ||
          c == 'E'))
      return std::nullopt;
  }
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end != t.c_str() + t.size() || errno == ERANGE || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::int64_t daysFromCivil(int y, int m, int d) {
  y -= m <= 2;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const auto yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy =
      (153 * static_cast<unsigned>(m + (m > 2 ? -3 : 9)) + 2) / 5 + static_cast<unsigned>(d) - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

std::optional<double> parseIsoTime(const std::string& text) {
  const std::string s = trim(text);
  int y = 0, mo = 0, d = 0, h = 0, mi = 0, n = 0;
  char sep = 0;
  if (std::sscanf(s.c_str(), "%4d-%2d-%2d%c%2d:%2d%n", &y, &mo, &d, &sep, &h, &mi, &n) != 6 || n != 16)
    return std::nullopt;
  if (sep != 'T' && sep != ' ') return std::nullopt;
  if (mo < 1 || mo > 12 || d < 1 || d > 31 || h > 23 || mi > 59 || y < 1900 || y > 2200) return std::nullopt;
  std::size_t i = 16;
  double sec = 0;
  if (i < s.size() && s[i] == ':') {
    std::size_t j = i + 1;
    while (j < s.size() && (std::isdigit(static_cast<unsigned char>(s[j])) || s[j] == '.')) ++j;
    const auto v = parseNumber(s.substr(i + 1, j - i - 1));
    if (!v || *v < 0 || *v >= 61) return std::nullopt;
    sec = *v;
    i = j;
  }
  double offset_s = 0;
  if (i < s.size()) {
    if (s[i] == 'Z' && i + 1 == s.size()) {
    } else if ((s[i] == '+' || s[i] == '-') && s.size() - i == 6 && s[i + 3] == ':') {
      int oh = 0, om = 0;
      if (std::sscanf(s.c_str() + i + 1, "%2d:%2d", &oh, &om) != 2) return std::nullopt;
      offset_s = (s[i] == '+' ? 1 : -1) * (oh * 3600.0 + om * 60.0);
    } else {
      return std::nullopt;
    }
  }
  return static_cast<double>(daysFromCivil(y, mo, d)) * 86400.0 + h * 3600.0 + mi * 60.0 + sec - offset_s;
}

}  // namespace poses_detail

}  // namespace sd
