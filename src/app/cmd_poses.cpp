#include "app/cmd_poses.h"

#include <algorithm>
#include <cstdio>

#include "io/pose_log.h"
#include "io/poses/registry.h"

namespace sd {

PoseReadResult convertPoses(const PosesArgs& a) {
  PoseReadOptions opt;
  opt.bad_lines = parseBadLinePolicy(a.bad_lines);
  PoseReadResult r = readPoses(a.input, a.format, opt);
  PoseLog out = r.poses;
  const auto& imu = r.imu.samples;
  for (PoseSample& s : out.samples) {
    if (s.pitch_deg || s.roll_deg || imu.empty()) continue;
    const auto it = std::upper_bound(imu.begin(), imu.end(), s.t_s,
                                     [](double t, const ImuSample& x) { return t < x.t_s; });
    if (it == imu.begin() || s.t_s - (it - 1)->t_s > 0.5) continue;
    s.pitch_deg = (it - 1)->pitch_deg;
    s.roll_deg = (it - 1)->roll_deg;
  }
  writePoseLog(a.out, out);
  if (!a.imu_out.empty()) {
    if (r.imu.samples.empty())
      throw std::runtime_error(a.input + ": the " + r.format + " log has no orientation stream");
    writeImuLog(a.imu_out, r.imu);
  }
  return r;
}

void addPosesCommand(CLI::App& app) {
  auto a = std::make_shared<PosesArgs>();
  CLI::App* cmd = app.add_subcommand("poses", "Read any pose log and write it as the generic pose CSV");
  cmd->add_option("FILE", a->input,
                  "pose log file or directory (KITTI oxts, comma2k19 segment, GoPro telemetry)")
      ->required();
  cmd->add_option("--poses-format", a->format, "format, or auto (detected from the content)")
      ->check(CLI::IsMember([] {
        std::vector<std::string> v{"auto"};
        for (const auto& f : poseFormats()) v.push_back(f);
        return v;
      }()));
  cmd->add_option("--bad-lines", a->bad_lines, "a bad line: stop (default) or skip and count it")
      ->check(CLI::IsMember({"stop", "skip"}));
  cmd->add_option("--out", a->out, "generic pose CSV to write (t_s,lat,lon,alt_m,heading_deg,...)")
      ->required();
  cmd->add_option("--imu-out", a->imu_out,
                  "also write the orientation stream as an IMU CSV (t_s,pitch_deg,roll_deg)");
  cmd->callback([a]() {
    const PoseReadResult r = convertPoses(*a);
    std::printf("%s: %s; written to %s\n", a->input.c_str(), r.summary().c_str(), a->out.c_str());
    for (const auto& m : r.bad_messages) std::printf("  skipped: %s\n", m.c_str());
  });
}

}  // namespace sd
