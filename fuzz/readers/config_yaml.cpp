// Config files (YAML, sections = stages; src/app/config_loader.cpp, src/core/config.cpp): `--config FILE`.
#include "../support.h"
#include "pipeline/config_loader.h"

SD_FUZZ_READER(config_yaml) { sd::loadConfig(sd::fuzz::writeScratch("config.yaml", data)); }
