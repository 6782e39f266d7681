#include "app/cli.h"

#include <CLI/CLI.hpp>

#include "app/cmd_align.h"
#include "app/cmd_calibrate.h"
#include "app/cmd_db.h"
#include "app/cmd_demo.h"
#include "app/cmd_devices.h"
#include "app/cmd_eval.h"
#include "app/cmd_poses.h"
#include "app/cmd_replay.h"
#include "app/cmd_run.h"
#include "app/cmd_synth.h"

namespace sd {

int runCli(int argc, char** argv) {
  CLI::App app{"SafeDrive: lane markers from earlier clear imagery when the camera cannot see them"};
  app.require_subcommand(1);
  // A bad flag is one line, like every other error (CLI11's default adds a second line about --help).
  // Set before the subcommands are added: they copy it.
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("safedrive: ") + e.what() + " (see --help)\n";
  });
  addAlignCommand(app);
  addSynthCommand(app);
  addEvalCommand(app);
  addReplayCommand(app);
  addDemoCommand(app);
  addDbCommand(app);
  addPosesCommand(app);
  addCalibrateCommand(app);
  addDevicesCommand(app);
  addRunCommand(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}

}  // namespace sd
