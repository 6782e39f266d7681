#include "test_support.h"

#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>

namespace sd::test {

std::string dataPath(const std::string& relative) {
  const std::filesystem::path p = std::filesystem::path(SAFEDRIVE_DATA_DIR) / relative;
  if (!std::filesystem::exists(p))
    FAIL("missing test data: " << p.string() << " (expected ../shared/data beside the project)");
  return p.string();
}

std::string configPath(const std::string& name) {
  return (std::filesystem::path(SAFEDRIVE_SOURCE_DIR) / "config" / (name + ".yaml")).string();
}

SafeDriveConfig projectConfig(const std::string& name) { return loadConfig(configPath(name)); }

std::filesystem::path tempDir(const std::string& tag) {
  static std::atomic<int> counter{0};
  const auto p =
      std::filesystem::temp_directory_path() /
      ("safedrive-test-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

RunResult runSafedrive(const std::string& args) {
  RunResult r;
  const std::string cmd = std::string("'") + SAFEDRIVE_BIN + "' " + args + " 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  REQUIRE_MESSAGE(pipe != nullptr, "cannot run " << cmd);
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace sd::test
