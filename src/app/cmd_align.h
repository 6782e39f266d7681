#pragma once
#include <CLI/CLI.hpp>

namespace sd {
/// `safedrive align`: the paper's method on one live frame against a database folder or one database image.
void addAlignCommand(CLI::App& app);
}  // namespace sd
