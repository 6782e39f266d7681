#pragma once

namespace sd {
/// Parses the command line and runs the chosen subcommand; returns the process exit code.
int runCli(int argc, char** argv);
}  // namespace sd
