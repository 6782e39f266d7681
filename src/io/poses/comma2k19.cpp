#include "io/poses/comma2k19.h"

#include <filesystem>

namespace sd {

using namespace poses_detail;
namespace fs = std::filesystem;

bool looksLikeComma2k19Gnss(const std::string& first_line) {
  try {
    const CsvReader csv = CsvReader::fromText(first_line + "\n", "header");
    return csv.findColumn("t_boot_s") && csv.findColumn("lat_deg") && csv.findColumn("lon_deg") &&
           csv.findColumn("bearing_deg");
  } catch (const CsvError&) {
    return false;
  }
}

std::string comma2k19GnssIn(const std::string& dir) {
  std::error_code ec;
  for (const fs::path& p : {fs::path(dir) / "csv" / "gnss_ublox.csv", fs::path(dir) / "gnss_ublox.csv"})
    if (fs::is_regular_file(p, ec)) return p.string();
  return {};
}

PoseReadResult readComma2k19GnssText(const std::string& text, const std::string& source,
                                     const PoseReadOptions& options) {
  try {
    CsvReader csv = CsvReader::fromText(text, source);
    Collector out("comma2k19", source, options);
    const int c_t = csv.column("t_boot_s"), c_lat = csv.column("lat_deg"), c_lon = csv.column("lon_deg");
    const int c_speed = csv.column("speed_mps"), c_alt = csv.column("alt_m"),
              c_bearing = csv.column("bearing_deg");
    forEachCsvRow(csv, out, [&] {
      PoseSample s;
      s.t_s = csv.number(c_t);
      s.lat_deg = csv.number(c_lat);
      s.lon_deg = csv.number(c_lon);
      s.speed_mps = optionalNonNegative(csv, c_speed);
      s.alt_m = csv.optionalNumber(c_alt);
      s.heading_deg = csv.optionalNumber(c_bearing);
      out.add(s, csv.where(c_t), csv.where(c_lat), csv.where(c_lon));
    });
    if (out.result().poses.samples.empty() && out.result().bad_lines == 0)
      throw PoseFormatError(source + ": no GNSS rows after the header");
    return out.finish();
  } catch (const PoseFormatError&) {
    throw;
  } catch (const CsvError& e) {
    throw PoseFormatError(e.what());
  }
}

PoseReadResult readComma2k19GnssFile(const std::string& path, const PoseReadOptions& options) {
  std::error_code ec;
  std::string file = path;
  if (fs::is_directory(path, ec)) {
    file = comma2k19GnssIn(path);
    if (file.empty()) throw PoseFormatError(path + ": no csv/gnss_ublox.csv in this directory");
  }
  return readComma2k19GnssText(readFile(file), file, options);
}

}  // namespace sd
