#include "io/jsonl_writer.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace sd {

JsonlWriter::JsonlWriter(const std::string& path, bool append) : path_(path) {
  const int flags = O_WRONLY | O_CREAT | O_CLOEXEC | (append ? O_APPEND : O_TRUNC);
  fd_ = ::open(path_.c_str(), flags, 0644);
  if (fd_ < 0) throw std::runtime_error(path_ + ": cannot open for writing: " + std::strerror(errno));
}

JsonlWriter::~JsonlWriter() {
  if (fd_ >= 0) ::close(fd_);
}

bool JsonlWriter::write(const nlohmann::json& obj) {
  std::string line;
  try {
    line = obj.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mu_);
    error_ = path_ + ": cannot serialise line " + std::to_string(lines_ + 1) + ": " + e.what();
    return false;
  }
  line += '\n';
  std::lock_guard<std::mutex> lock(mu_);
  std::size_t done = 0;
  while (done < line.size()) {
    const ssize_t n = ::write(fd_, line.data() + done, line.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      error_ = path_ + ": write failed at line " + std::to_string(lines_ + 1) + ": " + std::strerror(errno);
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  ++lines_;
  return true;
}

std::int64_t JsonlWriter::lines() const {
  std::lock_guard<std::mutex> lock(mu_);
  return lines_;
}

std::string JsonlWriter::error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return error_;
}

}  // namespace sd
