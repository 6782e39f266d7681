#include "pipeline/config_loader.h"

#include <cmath>

#include "core/config.h"

namespace sd {

std::string CameraOptions::check() const {
  if (!(hfov_deg > 1 && hfov_deg < 179)) return "hfov_deg must be in (1, 179)";
  return {};
}

extern const char* const kDefaultConfigYaml;  // config/default.yaml, compiled in

SafeDriveConfig loadConfig(const std::string& path, const std::vector<std::string>& overrides) {
  ConfigReader reader = path.empty()
                            ? ConfigReader::fromText(kDefaultConfigYaml, "<built-in config/default.yaml>")
                            : ConfigReader(path);
  for (const auto& o : overrides) reader.addOverride(o);
  SafeDriveConfig cfg;
  cfg.file = path;
  cfg.forEachSection([&](const char* name, auto& opt) { reader.section(name, opt); });
  reader.finish();
  return cfg;
}

std::vector<std::pair<std::string, std::string>> dumpConfig(SafeDriveConfig& cfg) {
  std::vector<std::pair<std::string, std::string>> out;
  cfg.forEachSection([&](const char* name, auto& opt) {
    ConfigDumper d;
    opt.visit(d);
    for (auto& [k, v] : d.items) out.emplace_back(std::string(name) + "." + k, v);
  });
  return out;
}

}  // namespace sd
