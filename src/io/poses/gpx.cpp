#include "io/poses/gpx.h"

#include <algorithm>

namespace sd {

using namespace poses_detail;

namespace {

// The value of attribute `name` in the start tag `tag` (between '<' and '>'), or nullopt.
std::optional<std::string> attribute(const std::string& tag, const std::string& name) {
  std::size_t pos = 0;
  while ((pos = tag.find(name, pos)) != std::string::npos) {
    const bool word_start = pos > 0 && std::isspace(static_cast<unsigned char>(tag[pos - 1]));
    std::size_t i = pos + name.size();
    while (i < tag.size() && std::isspace(static_cast<unsigned char>(tag[i]))) ++i;
    if (word_start && i < tag.size() && tag[i] == '=') {
      ++i;
      while (i < tag.size() && std::isspace(static_cast<unsigned char>(tag[i]))) ++i;
      if (i < tag.size() && (tag[i] == '"' || tag[i] == '\'')) {
        const char q = tag[i];
        const auto end = tag.find(q, i + 1);
        if (end == std::string::npos) return std::nullopt;
        return tag.substr(i + 1, end - i - 1);
      }
      return std::nullopt;
    }
    pos += name.size();
  }
  return std::nullopt;
}

// The text of the first element whose local name is `local` (prefix ignored) inside body, or nullopt.
std::optional<std::string> element(const std::string& body, const std::string& local) {
  std::size_t pos = 0;
  while ((pos = body.find('<', pos)) != std::string::npos) {
    std::size_t e = pos + 1;
    while (e < body.size() && !std::isspace(static_cast<unsigned char>(body[e])) && body[e] != '>' &&
           body[e] != '/')
      ++e;
    const std::string name = body.substr(pos + 1, e - pos - 1);
    const auto colon = name.find(':');
    const std::string ln = colon == std::string::npos ? name : name.substr(colon + 1);
    if (ln == local && !name.empty() && name[0] != '/') {
      const auto open_end = body.find('>', e);
      if (open_end == std::string::npos) return std::nullopt;
      if (body[open_end - 1] == '/') return std::string();
      const auto close = body.find("</" + name, open_end);
      if (close == std::string::npos) return std::nullopt;
      return trim(body.substr(open_end + 1, close - open_end - 1));
    }
    pos = e;
  }
  return std::nullopt;
}

}  // namespace

bool looksLikeGpx(const std::string& head) { return head.find("<gpx") != std::string::npos; }

PoseReadResult readGpxText(const std::string& text, const std::string& source,
                           const PoseReadOptions& options) {
  Collector out("gpx", source, options);
  if (trim(text).empty()) throw PoseFormatError(source + ": empty file");
  if (!looksLikeGpx(text)) throw PoseFormatError(source + ": no <gpx> element");
  struct Point {
    std::int64_t line;
    std::string tag, body;
  };
  std::vector<Point> points;
  std::size_t pos = 0;
  std::int64_t line = 1;
  std::size_t counted = 0;
  auto lineAt = [&](std::size_t p) {
    line += std::count(text.begin() + static_cast<std::ptrdiff_t>(counted),
                       text.begin() + static_cast<std::ptrdiff_t>(p), '\n');
    counted = p;
    return line;
  };
  while ((pos = text.find("<trkpt", pos)) != std::string::npos) {
    const std::int64_t l = lineAt(pos);
    const auto tag_end = text.find('>', pos);
    if (tag_end == std::string::npos) {
      out.bad(where(source, l, "trkpt") + ": start tag not closed");
      break;
    }
    Point p{l, text.substr(pos, tag_end - pos), {}};
    if (text[tag_end - 1] != '/') {
      const auto close = text.find("</trkpt>", tag_end);
      const auto next = text.find("<trkpt", tag_end);
      if (close == std::string::npos || (next != std::string::npos && next < close)) {
        out.bad(where(source, l, "trkpt") + ": no </trkpt>");
        pos = tag_end;
        continue;
      }
      p.body = text.substr(tag_end + 1, close - tag_end - 1);
      pos = close;
    } else {
      pos = tag_end;
    }
    points.push_back(std::move(p));
  }
  const bool timed = std::any_of(points.begin(), points.end(),
                                 [](const Point& p) { return element(p.body, "time").has_value(); });
  std::size_t index = 0;
  for (const Point& p : points) {
    try {
      auto num = [&](const std::optional<std::string>& v, const char* field) -> std::optional<double> {
        if (!v) return std::nullopt;
        const auto n = parseNumber(*v);
        if (!n) throw PoseFormatError(where(source, p.line, field) + ": '" + *v + "' is not a number");
        return n;
      };
      const auto lat = attribute(p.tag, "lat"), lon = attribute(p.tag, "lon");
      if (!lat) throw PoseFormatError(where(source, p.line, "lat") + ": trkpt without a lat attribute");
      if (!lon) throw PoseFormatError(where(source, p.line, "lon") + ": trkpt without a lon attribute");
      PoseSample s;
      s.lat_deg = *num(lat, "lat");
      s.lon_deg = *num(lon, "lon");
      s.alt_m = num(element(p.body, "ele"), "ele");
      const auto course = num(element(p.body, "course"), "course");
      if (course && (*course < 0 || *course > 360))
        throw PoseFormatError(where(source, p.line, "course") + ": outside [0, 360]");
      s.heading_deg = course;
      s.speed_mps = num(element(p.body, "speed"), "speed");
      if (s.speed_mps && *s.speed_mps < 0)
        throw PoseFormatError(where(source, p.line, "speed") + ": must not be negative");
      if (timed) {
        const auto t = element(p.body, "time");
        if (!t) throw PoseFormatError(where(source, p.line, "time") + ": missing in a track with times");
        const auto v = parseIsoTime(*t);
        if (!v) throw PoseFormatError(where(source, p.line, "time") + ": '" + *t + "' is not ISO 8601 UTC");
        s.t_s = *v;
      } else {
        s.t_s = static_cast<double>(index);
      }
      ++index;
      out.add(s, where(source, p.line, "time"), where(source, p.line, "lat"), where(source, p.line, "lon"));
    } catch (const PoseFormatError& e) {
      out.bad(e.what());
    }
  }
  return out.finish();
}

PoseReadResult readGpxFile(const std::string& path, const PoseReadOptions& options) {
  return readGpxText(readFile(path), path, options);
}

}  // namespace sd
