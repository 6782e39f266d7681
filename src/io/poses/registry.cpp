#include "io/poses/registry.h"

#include <filesystem>

#include "io/poses/comma2k19.h"
#include "io/poses/drivedata.h"
#include "io/poses/generic_csv.h"
#include "io/poses/gopro.h"
#include "io/poses/gpsd_json.h"
#include "io/poses/gpx.h"
#include "io/poses/kitti_oxts.h"
#include "io/poses/nmea.h"

namespace sd {

using namespace poses_detail;
namespace fs = std::filesystem;

const std::vector<std::string>& poseFormats() {
  static const std::vector<std::string> k = {"csv",   "drivedata", "nmea",      "gpx",
                                             "kitti", "gpsd",      "comma2k19", "gopro"};
  return k;
}

namespace {

void checkFormat(const std::string& format) {
  if (format == "auto") return;
  for (const auto& f : poseFormats())
    if (f == format) return;
  std::string all = "auto";
  for (const auto& f : poseFormats()) all += ", " + f;
  throw PoseFormatError("unknown pose format '" + format + "' (one of: " + all + ")");
}

}  // namespace

std::string detectPoseFormatText(const std::string& text) {
  const std::string head = text.substr(0, 4096);
  if (looksLikeGpx(head)) return "gpx";
  if (looksLikeDriveData(head)) return "drivedata";
  std::string first;
  for (const auto& l : splitLines(head)) {
    first = trim(l);
    if (!first.empty()) break;
  }
  if (first.rfind("\xEF\xBB\xBF", 0) == 0) first = first.substr(3);
  if (first.empty()) return {};
  if (looksLikeNmea(first)) return "nmea";
  if (looksLikeGpsdJson(first)) return "gpsd";
  if (looksLikeComma2k19Gnss(first)) return "comma2k19";
  if (looksLikeGoProGps5(first)) return "gopro";
  if (looksLikeGenericCsv(first)) return "csv";
  return {};
}

std::string detectPoseFormat(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw PoseFormatError(path + ": no such file or directory");
  if (fs::is_directory(path, ec)) {
    if (!kittiOxtsDir(path).empty()) return "kitti";
    if (!comma2k19GnssIn(path).empty()) return "comma2k19";
    if (fs::is_regular_file(fs::path(path) / "GPS5.csv", ec)) return "gopro";
    throw PoseFormatError(path +
                          ": a directory of no known pose format (KITTI oxts, comma2k19 segment, GoPro "
                          "telemetry)");
  }
  const std::string text = readFile(path);
  if (trim(text).empty()) throw PoseFormatError(path + ": empty file");
  const std::string f = detectPoseFormatText(text);
  if (f.empty())
    throw PoseFormatError(path + ": not a known pose format (give --poses-format; the first line is '" +
                          trim(splitLines(text.substr(0, 200)).front()) + "')");
  return f;
}

PoseReadResult readPoses(const std::string& path, const std::string& format, const PoseReadOptions& options) {
  checkFormat(format);
  const std::string f = format == "auto" ? detectPoseFormat(path) : format;
  if (f == "kitti") return readKittiOxtsDir(path, options);
  if (f == "comma2k19") return readComma2k19GnssFile(path, options);
  if (f == "gopro") return readGoProFile(path, options);
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw PoseFormatError(path + ": a directory, not a " + f + " file");
  return readPosesText(readFile(path), path, f, options);
}

PoseReadResult readPosesText(const std::string& text, const std::string& source, const std::string& format,
                             const PoseReadOptions& options) {
  checkFormat(format);
  std::string f = format;
  if (f == "auto") {
    if (trim(text).empty()) throw PoseFormatError(source + ": empty file");
    f = detectPoseFormatText(text);
    if (f.empty()) throw PoseFormatError(source + ": not a known pose format");
  }
  if (f == "csv") return readGenericCsvText(text, source, options);
  if (f == "drivedata") return readDriveDataText(text, source, options);
  if (f == "nmea") return readNmeaText(text, source, options);
  if (f == "gpx") return readGpxText(text, source, options);
  if (f == "gpsd") return readGpsdJsonText(text, source, options);
  if (f == "comma2k19") return readComma2k19GnssText(text, source, options);
  if (f == "gopro") return readGoProGps5Text(text, source, options);
  throw PoseFormatError(source + ": format " + f + " is a directory format, not a text");
}

}  // namespace sd
