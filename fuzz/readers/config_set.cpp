// `--set section.key=value` overrides (src/core/config.cpp): each line of the input is one --set flag,
// applied over the built-in config/default.yaml.
#include <sstream>
#include <string>
#include <vector>

#include "../support.h"
#include "pipeline/config_loader.h"

SD_FUZZ_READER(config_set) {
  std::vector<std::string> sets;
  std::istringstream in(data);
  for (std::string line; std::getline(in, line);) sets.push_back(line);
  sd::loadConfig("", sets);
}
