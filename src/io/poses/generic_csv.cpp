#include "io/poses/generic_csv.h"

#include <cmath>

namespace sd {

namespace {

PoseReadResult readGeneric(CsvReader csv, const PoseReadOptions& options) {
  poses_detail::Collector out("csv", csv.file(), options);
  const int c_t = csv.column("t_s"), c_lat = csv.column("lat"), c_lon = csv.column("lon");
  const auto c_alt = csv.findColumn("alt_m"), c_head = csv.findColumn("heading_deg");
  const auto c_pitch = csv.findColumn("pitch_deg"), c_roll = csv.findColumn("roll_deg");
  const auto c_speed = csv.findColumn("speed_mps"), c_acc = csv.findColumn("accuracy_m");
  auto opt = [&](std::optional<int> c) { return c ? csv.optionalNumber(*c) : std::nullopt; };
  auto nonNegative = [&](std::optional<int> c) {
    return c ? poses_detail::optionalNonNegative(csv, *c) : std::nullopt;
  };
  poses_detail::forEachCsvRow(csv, out, [&] {
    PoseSample s;
    s.t_s = csv.number(c_t);
    s.lat_deg = csv.number(c_lat);
    s.lon_deg = csv.number(c_lon);
    s.alt_m = opt(c_alt);
    s.heading_deg = opt(c_head);
    s.pitch_deg = opt(c_pitch);
    if (s.pitch_deg && std::abs(*s.pitch_deg) > 90.0)
      throw CsvError(csv.where(*c_pitch) + ": pitch " + csv.text(*c_pitch) + " outside [-90, 90]");
    s.roll_deg = opt(c_roll);
    s.speed_mps = nonNegative(c_speed);
    s.accuracy_m = nonNegative(c_acc);
    out.add(s, csv.where(c_t), csv.where(c_lat), csv.where(c_lon));
  });
  if (out.result().poses.samples.empty() && out.result().bad_lines == 0)
    throw PoseFormatError(csv.file() + ": no pose rows after the header");
  return out.finish();
}

}  // namespace

PoseReadResult readGenericCsvText(const std::string& text, const std::string& source,
                                  const PoseReadOptions& options) {
  try {
    return readGeneric(CsvReader::fromText(text, source), options);
  } catch (const PoseFormatError&) {
    throw;
  } catch (const CsvError& e) {  // header errors: no policy skips them
    throw PoseFormatError(e.what());
  }
}

PoseReadResult readGenericCsvFile(const std::string& path, const PoseReadOptions& options) {
  return readGenericCsvText(poses_detail::readFile(path), path, options);
}

bool looksLikeGenericCsv(const std::string& first_line) {
  try {
    const CsvReader csv = CsvReader::fromText(first_line + "\n", "header");
    return csv.findColumn("t_s") && csv.findColumn("lat") && csv.findColumn("lon");
  } catch (const CsvError&) {
    return false;
  }
}

}  // namespace sd
