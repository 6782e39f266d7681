#pragma once
// One JSON object per line (frames.jsonl). Each line goes to the kernel with one write(2) as soon as it is
// written, so a run stopped by SIGINT (or killed) keeps every line written so far, and a reader never sees a
// half line from this writer. Thread-safe.
#include <cstdint>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>

namespace sd {

class JsonlWriter {
 public:
  /// Creates (truncates) the file, or appends to it. Throws std::runtime_error naming the file.
  explicit JsonlWriter(const std::string& path, bool append = false);
  ~JsonlWriter();
  JsonlWriter(const JsonlWriter&) = delete;
  JsonlWriter& operator=(const JsonlWriter&) = delete;

  /// Writes `obj` as one line. Invalid UTF-8 in strings is replaced, NaN/inf become null. Never throws; false
  /// (see error()) when the line could not be written completely.
  bool write(const nlohmann::json& obj);

  std::int64_t lines() const;
  std::string error() const;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  mutable std::mutex mu_;
  std::int64_t lines_ = 0;
  std::string error_;
};

}  // namespace sd
