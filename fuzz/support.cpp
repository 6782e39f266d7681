#include "support.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>

namespace sd::fuzz {

std::map<std::string, Reader>& readers() {
  static std::map<std::string, Reader> r;
  return r;
}

const std::string& scratchDir() {
  static const std::string dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::string templ = std::string(tmp && *tmp ? tmp : "/tmp") + "/safedrive-fuzz-XXXXXX";
    if (!mkdtemp(templ.data())) {
      std::fprintf(stderr, "fuzz: cannot create %s\n", templ.c_str());
      std::abort();
    }
    // Removed when the process ends normally (libFuzzer's -max_total_time, the doctest run).
    static struct Remove {
      std::string path;
      ~Remove() {
        std::error_code ec;
        std::filesystem::remove_all(path, ec);
      }
    } remove{templ};
    return templ;
  }();
  return dir;
}

std::string writeScratch(const std::string& relative, const std::string& data) {
  const std::filesystem::path p = std::filesystem::path(scratchDir()) / relative;
  std::filesystem::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(data.data(), static_cast<std::streamsize>(data.size()));
  if (!out) {  // the harness's own fault: stop rather than report it as the reader's clean error
    std::fprintf(stderr, "fuzz: cannot write %s\n", p.c_str());
    std::abort();
  }
  return p.string();
}

bool runReader(Reader reader, const std::string& data, std::string* error) {
  try {
    reader(data);
    return true;
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return true;
  }
}

}  // namespace sd::fuzz
