// Times the synthetic street renderer: one 640x480 frame on one core (target <= 100 ms), and one
// 2048x1024 panorama. Usage: bench_render [--threads N] [--station S] [--save DIR] [--set section.key=value
// ...]
#include <tbb/global_control.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/time.h"
#include "sim/renderer.h"
#include "sim/rng.h"
#include "sim/scene.h"
#include "sim/world.h"

int main(int argc, char** argv) {
  int threads = 1;
  double station = 40;
  std::string save;
  sd::ConfigReader cfg("");
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--threads" && i + 1 < argc)
      threads = std::atoi(argv[++i]);
    else if (a == "--station" && i + 1 < argc)
      station = std::atof(argv[++i]);
    else if (a == "--save" && i + 1 < argc)
      save = argv[++i];
    else if (a == "--set" && i + 1 < argc)
      cfg.addOverride(argv[++i]);
    else {
      std::fprintf(
          stderr, "usage: bench_render [--threads N] [--station S] [--save DIR] [--set section.key=value]\n");
      return 2;
    }
  }
  sd::sim::WorldOptions wo;
  sd::sim::ConditionOptions co;
  cfg.section("world", wo);
  cfg.section("conditions", co);
  cfg.finish();
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism,
                         static_cast<std::size_t>(std::max(1, threads)));
  sd::Stopwatch sw;
  auto world = std::make_shared<const sd::sim::World>(wo, 1);
  sd::sim::Scene scene(world, 7);
  std::printf("world + scene setup: %.1f ms (%zu boxes, %zu billboards, %zu facades)\n", sw.ms(),
              world->boxes().size(), world->billboards().size(), world->facades().size());
  sd::sim::Renderer renderer(scene);
  const sd::CameraIntrinsics K = sd::CameraIntrinsics::fromFov(75, 640, 480);
  const sd::GeoPose pose = world->poseOnRoad(station, 1.75, 1.4, 0, -1, 0);
  std::vector<double> t;
  sd::sim::RenderOutput out;
  for (int k = 0; k < 5; ++k) {
    sw.reset();
    out = renderer.render(pose, K, co, static_cast<std::uint64_t>(k));
    t.push_back(sw.ms());
  }
  std::sort(t.begin(), t.end());
  std::printf("frame 640x480 on %d thread(s): median %.1f ms, min %.1f ms (target <= 100 ms on one core)\n",
              threads, t[t.size() / 2], t.front());
  sw.reset();
  const sd::sim::RenderOutput pano = renderer.renderPanorama(pose, 2048, co, 0);
  std::printf("panorama 2048x1024 on %d thread(s): %.1f ms\n", threads, sw.ms());
  if (!save.empty()) {
    std::filesystem::create_directories(save);
    cv::imwrite(save + "/frame.png", out.image);
    cv::imwrite(save + "/marker.png", out.marker * 30);
    cv::imwrite(save + "/pano.jpg", pano.image);
  }
  return 0;
}
