#pragma once
// A small strict CSV reader that finds columns by header name (formats.md: one header row, columns by name,
// extra columns ignored, order free, an empty cell means "not known", numbers in the C locale).
//
// Strict means: every row has exactly as many fields as the header, a number cell holds a whole finite number
// and nothing else, a duplicated header name is an error. Every error names file:line:column (1-based; the
// column also by name). Lenient only where real files need it: blanks, tabs and carriage returns around a
// cell are trimmed (the comma2k19 CSVs carry a stray CR after some cells, header included), blank lines are
// skipped, and a cell may be quoted ("a,b" with "" for a quote) but may not span lines.
#include <cstdint>
#include <istream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace sd {

class CsvError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CsvReader {
 public:
  /// Opens `path` and reads its header row. Throws CsvError naming the file.
  explicit CsvReader(const std::string& path);
  /// Reads CSV text; `name` stands for the file in messages.
  static CsvReader fromText(const std::string& text, const std::string& name);

  CsvReader(CsvReader&&) noexcept;
  CsvReader& operator=(CsvReader&&) noexcept;
  ~CsvReader();

  const std::string& file() const { return file_; }
  const std::vector<std::string>& header() const { return header_; }

  /// Index of a column, or nullopt when the header has no such name.
  std::optional<int> findColumn(const std::string& name) const;
  /// Index of a column that must exist; throws "file:1: missing column 'x' (columns: a,b,c)".
  int column(const std::string& name) const;
  /// The first of `names` that exists (for files whose columns go by several names), or nullopt.
  std::optional<int> findAnyColumn(const std::vector<std::string>& names) const;

  /// Advances to the next data row; false at the end of the file. Throws on a malformed row.
  bool next();
  /// 1-based line number of the current row in the file.
  std::int64_t line() const { return line_; }
  /// Number of data rows read so far.
  std::int64_t rows() const { return rows_; }

  /// The trimmed text of a cell of the current row.
  const std::string& text(int col) const;
  bool empty(int col) const { return text(col).empty(); }
  /// A finite number; an empty or malformed cell throws naming file:line:column.
  double number(int col) const;
  /// A finite number, or nullopt for an empty cell; a malformed cell throws.
  std::optional<double> optionalNumber(int col) const;
  /// A whole number (no fraction, no exponent); throws otherwise.
  std::int64_t integer(int col) const;

  /// "file:line:column (name)" of a cell of the current row, for messages of the caller's own checks.
  std::string where(int col) const;
  /// "file:line" of the current row.
  std::string whereLine() const;

 private:
  CsvReader() = default;
  void readHeader();
  bool readRecord(std::vector<std::string>& fields);
  [[noreturn]] void fail(int col, const std::string& what) const;

  std::string file_;
  std::unique_ptr<std::istream> in_;
  std::vector<std::string> header_;
  std::vector<std::string> cells_;
  std::int64_t line_ = 0;
  std::int64_t rows_ = 0;
};

}  // namespace sd
