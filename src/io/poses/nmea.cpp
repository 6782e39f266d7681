#include "io/poses/nmea.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>

namespace sd {

using namespace poses_detail;

namespace {

constexpr double kKnot = 1852.0 / 3600.0;

struct Epoch {
  double tod_s = 0;  // time of day
  int day = 0;       // midnights since the first epoch
  std::int64_t line = 0;
  std::optional<std::int64_t> date_days;  // from RMC
  std::optional<double> lat, lon, alt, speed, course;
  bool no_fix = false;
  bool has_position = false;
};

std::vector<std::string> splitFields(const std::string& s) {
  std::vector<std::string> f;
  std::size_t start = 0;
  for (;;) {
    const auto c = s.find(',', start);
    f.push_back(s.substr(start, c == std::string::npos ? std::string::npos : c - start));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  return f;
}

class FieldError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Sentence {
  std::string type;  // RMC, GGA, VTG
  std::vector<std::string> f;
  const std::string* source;
  std::int64_t line;

  std::string at(std::size_t i, const char* name) const {
    if (i >= f.size())
      throw FieldError(where(*source, line, type + " " + name) + ": missing (sentence has " +
                       std::to_string(f.size()) + " fields)");
    return f[i];
  }
  [[noreturn]] void fail(const char* name, const std::string& what) const {
    throw FieldError(where(*source, line, type + " " + name) + ": " + what);
  }
  std::optional<double> number(std::size_t i, const char* name) const {
    const std::string t = at(i, name);
    if (t.empty()) return std::nullopt;
    const auto v = parseNumber(t);
    if (!v) fail(name, "'" + t + "' is not a number");
    return v;
  }
  // ddmm.mmmm / dddmm.mmmm with its hemisphere letter.
  std::optional<double> angle(std::size_t i, const char* name, char pos, char neg, double max) const {
    const std::string t = at(i, name), h = at(i + 1, name);
    if (t.empty() && h.empty()) return std::nullopt;
    const auto v = parseNumber(t);
    if (!v || *v < 0) fail(name, "'" + t + "' is not ddmm.mmmm");
    const double deg = std::floor(*v / 100.0), min = *v - deg * 100.0;
    if (min >= 60.0) fail(name, "'" + t + "' has " + std::to_string(min) + " minutes");
    double out = deg + min / 60.0;
    if (out > max) fail(name, "'" + t + "' is beyond " + std::to_string(static_cast<int>(max)) + " degrees");
    if (h.size() != 1 || (h[0] != pos && h[0] != neg))
      fail(name, "hemisphere '" + h + "' is neither " + pos + " nor " + neg);
    return h[0] == neg ? -out : out;
  }
  std::optional<double> timeOfDay(std::size_t i) const {
    const std::string t = at(i, "time");
    if (t.empty()) return std::nullopt;
    const auto v = parseNumber(t);
    if (!v || t.size() < 6 || *v < 0) fail("time", "'" + t + "' is not hhmmss.ss");
    const int hh = static_cast<int>(*v / 10000), mm = static_cast<int>(std::fmod(*v, 10000.0) / 100);
    const double ss = std::fmod(*v, 100.0);
    if (hh > 23 || mm > 59 || ss >= 61) fail("time", "'" + t + "' is not a time of day");
    return hh * 3600.0 + mm * 60.0 + ss;
  }
};

}  // namespace

unsigned nmeaChecksum(const std::string& body) {
  unsigned cs = 0;
  for (unsigned char c : body) cs ^= c;
  return cs;
}

bool looksLikeNmea(const std::string& line) {
  const std::string t = trim(line);
  if (t.size() < 7 || t[0] != '$') return false;
  for (int i = 1; i <= 5; ++i)
    if (!std::isupper(static_cast<unsigned char>(t[static_cast<std::size_t>(i)]))) return false;
  return t[6] == ',';
}

PoseReadResult readNmeaText(const std::string& text, const std::string& source,
                            const PoseReadOptions& options) {
  Collector out("nmea", source, options);
  std::vector<Epoch> epochs;
  bool open = false;  // the last epoch may still receive sentences
  const std::vector<std::string> lines = splitLines(text);
  std::int64_t sentences = 0;
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const auto line_no = static_cast<std::int64_t>(li + 1);
    const std::string t = trim(lines[li]);
    if (t.empty()) continue;
    try {
      if (t[0] != '$') throw FieldError(where(source, line_no, "sentence") + ": does not start with '$'");
      const auto star = t.rfind('*');
      if (star == std::string::npos || star + 3 != t.size())
        throw FieldError(where(source, line_no, "checksum") + ": no '*HH' checksum at the end");
      const std::string body = t.substr(1, star - 1);
      unsigned given = 0;
      const std::string hex = t.substr(star + 1);
      if (!std::isxdigit(static_cast<unsigned char>(hex[0])) ||
          !std::isxdigit(static_cast<unsigned char>(hex[1])) || std::sscanf(hex.c_str(), "%2x", &given) != 1)
        throw FieldError(where(source, line_no, "checksum") + ": '" + hex + "' is not two hex digits");
      const unsigned want = nmeaChecksum(body);
      if (given != want) {
        char buf[80];
        std::snprintf(buf, sizeof buf, ": checksum %02X, the sentence sums to %02X", given, want);
        throw FieldError(where(source, line_no, "checksum") + buf);
      }
      ++sentences;
      Sentence s{"", splitFields(body), &source, line_no};
      const std::string& addr = s.f[0];
      if (addr.size() != 5) continue;  // proprietary ($PXXX) and others: not ours
      const std::string talker = addr.substr(0, 2);
      s.type = addr.substr(2);
      if (s.type != "RMC" && s.type != "GGA" && s.type != "VTG") continue;
      if (talker != "GP" && talker != "GN" && talker != "GL" && talker != "GA") continue;

      if (s.type == "VTG") {  // course and speed of the epoch just read
        const auto course = s.number(1, "course");
        const auto kmh = s.number(7, "speed_kmh");
        const auto knots = s.number(5, "speed_knots");
        if (course && (*course < 0 || *course > 360)) s.fail("course", "outside [0, 360]");
        if (!open || epochs.empty()) continue;
        Epoch& e = epochs.back();
        if (!e.course && course) e.course = course;
        if (!e.speed && (kmh || knots)) e.speed = kmh ? *kmh / 3.6 : *knots * kKnot;
        continue;
      }
      const auto tod = s.timeOfDay(1);
      if (!tod) s.fail("time", "empty");
      std::optional<double> lat, lon, alt, speed, course;
      std::optional<std::int64_t> date;
      bool no_fix = false;
      if (s.type == "RMC") {
        const std::string status = s.at(2, "status");
        if (status != "A" && status != "V") s.fail("status", "'" + status + "' is neither A nor V");
        no_fix = status == "V";
        lat = s.angle(3, "lat", 'N', 'S', 90);
        lon = s.angle(5, "lon", 'E', 'W', 180);
        const auto knots = s.number(7, "speed_knots");
        if (knots && *knots < 0) s.fail("speed_knots", "negative");
        if (knots) speed = *knots * kKnot;
        course = s.number(8, "course");
        if (course && (*course < 0 || *course > 360)) s.fail("course", "outside [0, 360]");
        const std::string d = s.at(9, "date");
        if (!d.empty()) {
          int dd = 0, mm = 0, yy = 0;
          if (d.size() != 6 || std::sscanf(d.c_str(), "%2d%2d%2d", &dd, &mm, &yy) != 3 || dd < 1 || dd > 31 ||
              mm < 1 || mm > 12)
            s.fail("date", "'" + d + "' is not ddmmyy");
          date = daysFromCivil(yy < 80 ? 2000 + yy : 1900 + yy, mm, dd);
        }
      } else {  // GGA
        const auto q = s.number(6, "quality");
        no_fix = !q || *q == 0;
        lat = s.angle(2, "lat", 'N', 'S', 90);
        lon = s.angle(4, "lon", 'E', 'W', 180);
        alt = s.number(9, "alt");
      }
      if (!no_fix && (!lat || !lon)) s.fail("lat", "empty in a sentence with a fix");
      if (!open || epochs.empty() || std::abs(epochs.back().tod_s - *tod) > 1e-6) {
        Epoch e;
        e.tod_s = *tod;
        e.line = line_no;
        if (!epochs.empty()) {
          e.day = epochs.back().day;
          if (*tod < epochs.back().tod_s - 43200) ++e.day;  // past midnight
        }
        epochs.push_back(e);
        open = true;
      }
      Epoch& e = epochs.back();
      e.no_fix = e.no_fix || no_fix;
      if (date && !e.date_days) e.date_days = date;
      if (lat && lon && (!e.has_position || s.type == "GGA")) {
        e.lat = lat;
        e.lon = lon;
        e.has_position = true;
      }
      if (alt) e.alt = alt;
      if (speed && !e.speed) e.speed = speed;
      if (course && !e.course) e.course = course;
    } catch (const FieldError& err) {
      out.bad(err.what());
    }
  }
  if (sentences == 0 && out.result().bad_lines == 0)
    throw PoseFormatError(source + ": no NMEA sentence (empty file?)");
  // The date: from the first epoch that has one, counted back and forth by midnights.
  std::optional<std::int64_t> base_day;
  for (const Epoch& e : epochs) {
    if (e.date_days) {
      base_day = *e.date_days - e.day;
      break;
    }
  }
  for (const Epoch& e : epochs) {
    if (e.no_fix || !e.has_position) {
      out.noFix();
      continue;
    }
    PoseSample p;
    p.t_s = static_cast<double>(base_day.value_or(0) + e.day) * 86400.0 + e.tod_s;
    p.lat_deg = *e.lat;
    p.lon_deg = *e.lon;
    p.alt_m = e.alt;
    p.speed_mps = e.speed;
    p.heading_deg = e.course;
    const std::string w = where(source, e.line, "time");
    out.add(p, w, where(source, e.line, "lat"), where(source, e.line, "lon"));
  }
  return out.finish();
}

PoseReadResult readNmeaFile(const std::string& path, const PoseReadOptions& options) {
  return readNmeaText(readFile(path), path, options);
}

}  // namespace sd
