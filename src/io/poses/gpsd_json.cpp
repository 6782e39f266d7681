#include "io/poses/gpsd_json.h"

#include <cmath>
#include <nlohmann/json.hpp>

namespace sd {

using namespace poses_detail;

namespace {

class TpvError : public std::runtime_error {
 public:
  TpvError(std::string field, const std::string& what) : std::runtime_error(what), field(std::move(field)) {}
  std::string field;
};

std::optional<double> num(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!it->is_number()) throw TpvError(key, "not a number");
  const double v = it->get<double>();
  if (!std::isfinite(v)) throw TpvError(key, "not finite");
  return v;
}

}  // namespace

bool looksLikeGpsdJson(const std::string& first_line) {
  const std::string t = trim(first_line);
  return !t.empty() && t[0] == '{' && t.find("\"class\"") != std::string::npos;
}

std::optional<GpsdFix> gpsdTpvToSample(const std::string& line, std::string* bad_field) {
  try {
    const nlohmann::json j = nlohmann::json::parse(line);
    if (!j.is_object()) throw TpvError("json", "not a JSON object");
    const auto cls = j.find("class");
    if (cls == j.end() || !cls->is_string()) throw TpvError("class", "no class");
    if (cls->get<std::string>() != "TPV") return std::nullopt;
    GpsdFix f;
    const auto mode = num(j, "mode");
    f.mode = mode ? static_cast<int>(*mode) : 0;
    if (f.mode < 2) return f;  // no fix: mode 0/1
    const auto lat = num(j, "lat"), lon = num(j, "lon");
    std::optional<double> t;
    const auto it = j.find("time");
    if (it != j.end() && it->is_string()) {
      t = parseIsoTime(it->get<std::string>());
      if (!t) throw TpvError("time", "'" + it->get<std::string>() + "' is not ISO 8601 UTC");
    } else if (it != j.end() && it->is_number()) {
      t = it->get<double>();
    } else if (it != j.end() && !it->is_null()) {
      throw TpvError("time", "neither a string nor a number");
    }
    if (!lat || !lon || !t) {
      f.mode = 1;  // a fix without a position or a time is no fix
      return f;
    }
    PoseSample& s = f.sample;
    s.t_s = *t;
    s.lat_deg = *lat;
    s.lon_deg = *lon;
    s.alt_m = num(j, "altHAE");
    if (!s.alt_m) s.alt_m = num(j, "alt");
    s.heading_deg = num(j, "track");
    if (s.heading_deg && (*s.heading_deg < 0 || *s.heading_deg > 360))
      throw TpvError("track", "outside [0, 360]");
    s.speed_mps = num(j, "speed");
    if (s.speed_mps && *s.speed_mps < 0) throw TpvError("speed", "must not be negative");
    const auto epx = num(j, "epx"), epy = num(j, "epy");
    if ((epx && *epx < 0) || (epy && *epy < 0)) throw TpvError(epx && *epx < 0 ? "epx" : "epy", "negative");
    if (epx && epy) s.accuracy_m = std::sqrt(0.5 * (*epx * *epx + *epy * *epy));
    return f;
  } catch (const TpvError& e) {
    if (bad_field) *bad_field = e.field;
    throw std::runtime_error(e.what());
  } catch (const nlohmann::json::exception& e) {
    if (bad_field) *bad_field = "json";
    throw std::runtime_error(std::string("not JSON: ") + e.what());
  }
}

PoseReadResult readGpsdJsonText(const std::string& text, const std::string& source,
                                const PoseReadOptions& options) {
  Collector out("gpsd", source, options);
  const std::vector<std::string> lines = splitLines(text);
  bool any = false;
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const auto line_no = static_cast<std::int64_t>(li + 1);
    const std::string t = trim(lines[li]);
    if (t.empty()) continue;
    any = true;
    std::string field = "json";
    std::optional<GpsdFix> f;
    try {
      f = gpsdTpvToSample(t, &field);
    } catch (const std::runtime_error& e) {
      out.bad(where(source, line_no, field) + ": " + e.what());
      continue;
    }
    if (!f) continue;
    if (f->mode < 2) {
      out.noFix();
      continue;
    }
    auto& samples = out.result().poses.samples;
    if (!samples.empty() && f->sample.t_s == samples.back().t_s) {  // the same epoch again, more complete
      PoseSample& b = samples.back();
      const PoseSample& s = f->sample;
      if (std::abs(s.lat_deg) <= 90 && std::abs(s.lon_deg) <= 180) {
        b.lat_deg = s.lat_deg;
        b.lon_deg = s.lon_deg;
      }
      if (s.alt_m) b.alt_m = s.alt_m;
      if (s.heading_deg) b.heading_deg = s.heading_deg;
      if (s.speed_mps) b.speed_mps = s.speed_mps;
      if (s.accuracy_m) b.accuracy_m = s.accuracy_m;
      continue;
    }
    out.add(f->sample, where(source, line_no, "time"), where(source, line_no, "lat"),
            where(source, line_no, "lon"));
  }
  if (!any) throw PoseFormatError(source + ": empty file");
  return out.finish();
}

PoseReadResult readGpsdJsonFile(const std::string& path, const PoseReadOptions& options) {
  return readGpsdJsonText(readFile(path), path, options);
}

}  // namespace sd
