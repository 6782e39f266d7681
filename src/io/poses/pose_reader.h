#pragma once
// Pose-log readers: one module per format in this folder, every one giving the same stream (sd::PoseLog, and
// an sd::ImuLog where the format carries orientation apart from the fixes), with one bad-line policy and
// errors that name the file, the line and the field ("FILE:LINE (FIELD): what is wrong").
//
// Each reader has a text entry point (`read<Format>Text(text, source, options)`, for the fuzz targets and for
// tests) and a path entry point; directory formats (KITTI oxts) take the texts of their files instead.
//
// The stream, whatever the format: t_s strictly increasing (seconds on the clock the format's frames use),
// latitude in [-90, 90], longitude in [-180, 180], heading clockwise from north in [0, 360) or unknown (the
// interpolator then derives it from motion), pitch positive nose up, roll positive right side down (the
// project's camera convention, core/rotation.h), speed and accuracy not negative. A file or a directory with
// no usable fix is an error, never an empty success.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "io/csv.h"
#include "io/pose_log.h"

namespace sd {

/// A bad line (malformed, bad checksum, out of range, time not increasing): stop at the first, or skip it and
/// count it. Lines that parse but carry no fix (NMEA status V, gpsd mode < 2, GoPro gps_fix < 2) are not bad:
/// they are counted apart in PoseReadResult::no_fix.
enum class BadLinePolicy { kStop, kSkip };

struct PoseReadOptions {
  BadLinePolicy bad_lines = BadLinePolicy::kStop;  ///< what a bad line does
  std::size_t keep_messages = 20;                  ///< how many bad-line messages PoseReadResult keeps
};

struct PoseReadResult {
  std::string format;                     ///< the reader's name (poseFormats())
  PoseLog poses;                          ///< the fixes
  ImuLog imu;                             ///< orientation apart from the fixes (GoPro CORI/GRAV), else empty
  std::int64_t bad_lines = 0;             ///< lines skipped as bad (policy kSkip)
  std::int64_t no_fix = 0;                ///< lines or epochs that said "no fix"
  std::vector<std::string> bad_messages;  ///< the first keep_messages bad-line messages
  std::string summary() const;            ///< "N fixes (format F), B bad lines skipped, K without a fix"
};

/// Thrown for a bad line under kStop, and for what no policy can skip (no such file, empty file, no header,
/// no fix at all). A CsvError so that callers of the older readers keep working.
class PoseFormatError : public CsvError {
 public:
  using CsvError::CsvError;
};

BadLinePolicy parseBadLinePolicy(const std::string& name);  ///< "stop" | "skip"; throws std::invalid_argument

namespace poses_detail {

/// "source:line (field)".
std::string where(const std::string& source, std::int64_t line, const std::string& field);

/// Collects the fixes of one read and applies the policy and the common checks.
class Collector {
 public:
  Collector(std::string format, std::string source, const PoseReadOptions& options);
  /// A bad line: throws PoseFormatError(message) under kStop, else counts it.
  void bad(const std::string& message);
  /// Checks the common rules (time increasing, ranges) and appends; a violation is a bad line at `where`.
  /// Returns whether the sample was kept.
  bool add(PoseSample s, const std::string& where_time, const std::string& where_lat,
           const std::string& where_lon);
  void noFix() { ++r_.no_fix; }
  PoseReadResult& result() { return r_; }
  /// The result; throws PoseFormatError naming the source when no fix was kept.
  PoseReadResult finish();

 private:
  PoseReadOptions opt_;
  PoseReadResult r_;
};

/// The row loop of a CSV format under the bad-line policy: row() for each data row, in order. A CsvError
/// (a malformed row, or one that row() throws) is a bad line for `out`; a PoseFormatError ends the read.
/// `csv.rows()` counts the rows read, malformed ones too.
template <class Row>
void forEachCsvRow(CsvReader& csv, Collector& out, Row&& row) {
  for (;;) {
    try {
      if (!csv.next()) break;
      row();
    } catch (const PoseFormatError&) {
      throw;
    } catch (const CsvError& e) {
      out.bad(e.what());
    }
  }
}

/// A cell of the current row as CsvReader::optionalNumber(); a negative value (a speed, an accuracy) throws
/// CsvError "file:line:column (name): TEXT must not be negative", a bad line.
inline std::optional<double> optionalNonNegative(const CsvReader& csv, int col) {
  const auto v = csv.optionalNumber(col);
  if (v && *v < 0) throw CsvError(csv.where(col) + ": " + csv.text(col) + " must not be negative");
  return v;
}

/// Reads a whole file; throws PoseFormatError naming it when it cannot be read.
std::string readFile(const std::string& path);
/// Splits text into lines (LF or CRLF); the last line may lack its newline.
std::vector<std::string> splitLines(const std::string& text);
std::string trim(const std::string& s);
/// A whole finite number, or nullopt.
std::optional<double> parseNumber(const std::string& s);
/// ISO 8601 UTC "YYYY-MM-DDTHH:MM:SS[.fff][Z|+hh:mm|-hh:mm]" (also with a blank for the T) to Unix seconds.
std::optional<double> parseIsoTime(const std::string& s);
/// Days since 1970-01-01 of a civil date.
std::int64_t daysFromCivil(int y, int m, int d);

}  // namespace poses_detail

}  // namespace sd
