#pragma once
#include <string>

namespace CLI {
class App;
}

namespace sd {
/// Registers `safedrive synth`: renders a synthetic street recording with exact ground truth.
void addSynthCommand(CLI::App& app);
}  // namespace sd
