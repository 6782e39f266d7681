#include "app/cli.h"

#include <CLI/CLI.hpp>

#include "app/cmd_align.h"
#include "app/cmd_demo.h"
#include "app/cmd_eval.h"
#include "app/cmd_replay.h"
#include "app/cmd_synth.h"

namespace sd {

int runCli(int argc, char** argv) {
  CLI::App app{"SafeDrive: lane markers from earlier clear imagery when the camera cannot see them"};
  app.require_subcommand(1);
  addAlignCommand(app);
  addSynthCommand(app);
  addEvalCommand(app);
  addReplayCommand(app);
  addDemoCommand(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}

}  // namespace sd
