#pragma once
namespace CLI {
class App;
}

namespace sd {
/// Registers `safedrive eval`: scores a run folder against a synth recording's truth.
void addEvalCommand(CLI::App& app);
}  // namespace sd
