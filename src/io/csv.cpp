#include "io/csv.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace sd {

namespace {

std::string trimCell(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

bool blankLine(const std::string& s) { return s.find_first_not_of(" \t\r") == std::string::npos; }

// Splits one physical line into fields; quoted fields may hold commas and "" for a quote.
// Returns an empty string on success, else what is wrong and (in bad_col) the 1-based field where.
std::string splitLine(const std::string& line, std::vector<std::string>& fields, int& bad_col) {
  fields.clear();
  std::string cur;
  bool quoted = false, was_quoted = false, after_quote = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < line.size() && line[i + 1] == '"') {
          cur += '"';
          ++i;
        } else {
          quoted = false;
          after_quote = true;
        }
      } else {
        cur += c;
      }
      continue;
    }
    if (c == ',') {
      fields.push_back(was_quoted ? cur : trimCell(cur));
      cur.clear();
      was_quoted = after_quote = false;
    } else if (c == '"' && trimCell(cur).empty() && !was_quoted) {
      cur.clear();
      quoted = was_quoted = true;
    } else if (after_quote) {
      if (c != ' ' && c != '\t' && c != '\r') {
        bad_col = static_cast<int>(fields.size()) + 1;
        return "text after a closing quote";
      }
    } else {
      cur += c;
    }
  }
  if (quoted) {
    bad_col = static_cast<int>(fields.size()) + 1;
    return "unterminated quote (a cell may not span lines)";
  }
  fields.push_back(was_quoted ? cur : trimCell(cur));
  return {};
}

}  // namespace

CsvReader::CsvReader(const std::string& path) : file_(path) {
  auto f = std::make_unique<std::ifstream>(path, std::ios::binary);
  if (!*f) throw CsvError(path + ": cannot open CSV file");
  in_ = std::move(f);
  readHeader();
}

CsvReader CsvReader::fromText(const std::string& text, const std::string& name) {
  CsvReader r;
  r.file_ = name;
  r.in_ = std::make_unique<std::istringstream>(text);
  r.readHeader();
  return r;
}

CsvReader::CsvReader(CsvReader&&) noexcept = default;
CsvReader& CsvReader::operator=(CsvReader&&) noexcept = default;
CsvReader::~CsvReader() = default;

bool CsvReader::readRecord(std::vector<std::string>& fields) {
  std::string raw;
  while (std::getline(*in_, raw)) {
    ++line_;
    if (blankLine(raw)) continue;
    int bad_col = 0;
    if (std::string err = splitLine(raw, fields, bad_col); !err.empty()) {
      throw CsvError(file_ + ":" + std::to_string(line_) + ":" + std::to_string(bad_col) + ": " + err);
    }
    return true;
  }
  if (in_->bad()) throw CsvError(file_ + ":" + std::to_string(line_) + ": read error");
  return false;
}

void CsvReader::readHeader() {
  if (!readRecord(header_)) throw CsvError(file_ + ": empty CSV file (no header row)");
  // A UTF-8 byte order mark would otherwise become part of the first column's name.
  if (header_[0].rfind("\xEF\xBB\xBF", 0) == 0) header_[0] = trimCell(header_[0].substr(3));
  std::set<std::string> seen;
  for (std::size_t i = 0; i < header_.size(); ++i) {
    const std::string where = file_ + ":" + std::to_string(line_) + ":" + std::to_string(i + 1);
    if (header_[i].empty()) throw CsvError(where + ": empty column name in the header");
    if (!seen.insert(header_[i]).second)
      throw CsvError(where + ": duplicated column name '" + header_[i] + "'");
  }
}

std::optional<int> CsvReader::findColumn(const std::string& name) const {
  for (std::size_t i = 0; i < header_.size(); ++i) {
    if (header_[i] == name) return static_cast<int>(i);
  }
  return std::nullopt;
}

std::optional<int> CsvReader::findAnyColumn(const std::vector<std::string>& names) const {
  for (const auto& n : names) {
    if (auto c = findColumn(n)) return c;
  }
  return std::nullopt;
}

int CsvReader::column(const std::string& name) const {
  if (auto c = findColumn(name)) return *c;
  std::string have;
  for (const auto& h : header_) have += (have.empty() ? "" : ",") + h;
  throw CsvError(file_ + ":1: missing column '" + name + "' (columns: " + have + ")");
}

bool CsvReader::next() {
  if (!readRecord(cells_)) {
    cells_.clear();
    return false;
  }
  ++rows_;
  if (cells_.size() != header_.size()) {
    const int col = static_cast<int>(std::min(cells_.size(), header_.size())) + 1;
    throw CsvError(file_ + ":" + std::to_string(line_) + ":" + std::to_string(col) + ": row has " +
                   std::to_string(cells_.size()) + " fields, the header has " +
                   std::to_string(header_.size()));
  }
  return true;
}

std::string CsvReader::whereLine() const { return file_ + ":" + std::to_string(line_); }

std::string CsvReader::where(int col) const {
  std::string s = whereLine() + ":" + std::to_string(col + 1);
  if (col >= 0 && col < static_cast<int>(header_.size()))
    s += " (" + header_[static_cast<std::size_t>(col)] + ")";
  return s;
}

void CsvReader::fail(int col, const std::string& what) const { throw CsvError(where(col) + ": " + what); }

const std::string& CsvReader::text(int col) const {
  if (col < 0 || col >= static_cast<int>(cells_.size())) fail(col, "no such cell (no current row?)");
  return cells_[static_cast<std::size_t>(col)];
}

std::optional<double> CsvReader::optionalNumber(int col) const {
  const std::string& t = text(col);
  if (t.empty()) return std::nullopt;
  const char* b = t.data();
  const char* e = t.data() + t.size();
  if (*b == '+') ++b;  // from_chars refuses a plus sign that the C locale accepts
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || ptr != e || b == e) fail(col, "'" + t + "' is not a number");
  if (!std::isfinite(v)) fail(col, "'" + t + "' is not a finite number");
  return v;
}

double CsvReader::number(int col) const {
  if (auto v = optionalNumber(col)) return *v;
  fail(col, "empty cell where a number is required");
}

std::int64_t CsvReader::integer(int col) const {
  const std::string& t = text(col);
  if (t.empty()) fail(col, "empty cell where a whole number is required");
  const char* b = t.data();
  const char* e = t.data() + t.size();
  if (*b == '+') ++b;
  std::int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || ptr != e || b == e) fail(col, "'" + t + "' is not a whole number");
  return v;
}

}  // namespace sd
