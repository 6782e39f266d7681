#pragma once
namespace CLI {
class App;
}

namespace sd {
/// `safedrive demo`: synthesize a drive (cached), replay it through the pipeline, score it against the truth.
void addDemoCommand(CLI::App& app);
}  // namespace sd
