#pragma once
#include <string>

namespace CLI {
class App;
}

namespace sd {
/// Registers `safedrive synth`: renders a synthetic street recording with exact ground truth.
void addSynthCommand(CLI::App& app);
/// The progress bar `safedrive synth` draws on stderr (phase name and fraction done).
void drawSynthProgress(const std::string& phase, double fraction);
}  // namespace sd
