// A synth folder's truth/live.jsonl as `safedrive eval --truth` reads it (src/sim/truth.cpp).
#include "../support.h"
#include "sim/truth.h"

SD_FUZZ_READER(truth_jsonl) {
  const std::string p = sd::fuzz::writeScratch("synth/truth/live.jsonl", data);
  sd::sim::TruthSet::load(p.substr(0, p.size() - 17));
}
