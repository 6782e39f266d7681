#pragma once
// Helpers shared by the tests: paths to ../shared/data, temporary folders, running the safedrive binary.
#include <filesystem>
#include <string>

#include "app/config_loader.h"

namespace sd::test {

/// Absolute path of a file or folder under ../shared/data; fails the current test, naming the path, when
/// absent.
std::string dataPath(const std::string& relative);
/// Path of a project config file: configPath("paper") is config/paper.yaml of the source tree.
std::string configPath(const std::string& name);
/// The project's config/NAME.yaml as the program reads it (tests load the real file, never a copy of it).
SafeDriveConfig projectConfig(const std::string& name);
/// A fresh empty folder under the system temp dir, unique to this process and call.
std::filesystem::path tempDir(const std::string& tag);

struct RunResult {
  int exit_code = -1;
  std::string output;  ///< stdout and stderr together
};
/// Runs the built safedrive binary with the given argument string (shell-quoted by the caller).
RunResult runSafedrive(const std::string& args);

}  // namespace sd::test
