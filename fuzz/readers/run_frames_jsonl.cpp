// A run's frames.jsonl as `safedrive eval --run` reads it back (src/sim/evaluation.cpp).
#include "../support.h"
#include "sim/evaluation.h"

SD_FUZZ_READER(run_frames_jsonl) {
  const std::string p = sd::fuzz::writeScratch("run/frames.jsonl", data);
  sd::sim::readRunFrames(p.substr(0, p.size() - 13));
}
