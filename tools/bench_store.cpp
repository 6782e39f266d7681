// Imagery store benchmark (issue 9): build rate of a store of N views (default 100,000) in batched
// transactions, and the time of nearest-view queries among them (the R*Tree lookup plus the folder source's
// choice, as StoreViewSource::nearest does per candidate request), median and p95.
//
//   bench_store [N] [STORE]   (default: 100000 views in a temporary file, removed afterwards)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/geodesy.h"
#include "io/imagery_store.h"
#include "io/store_view_source.h"

using namespace sd;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  const long n = argc > 1 ? std::atol(argv[1]) : 100000;
  const fs::path path = argc > 2 ? fs::path(argv[2]) : fs::temp_directory_path() / "safedrive-bench-store.sqlite";
  fs::remove(path);
  fs::remove(path.string() + "-wal");
  fs::remove(path.string() + "-shm");
  // A small real JPEG for every view (the bytes do not change the index's speed; a real build's rate with
  // 640x480 frames is printed by `safedrive db build`).
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(90, 120, 150));
  std::vector<unsigned char> buf;
  cv::imencode(".jpg", img, buf);
  const std::string jpeg(buf.begin(), buf.end());
  // Views along random drives over a 20 km x 20 km area, one every 2 m.
  std::mt19937 rng(1);
  const LocalEnu enu(44.97, -93.27);
  std::uniform_real_distribution<double> u(-10000, 10000), h(0, 360);
  std::vector<Eigen::Vector3d> pos;
  pos.reserve(static_cast<std::size_t>(n));
  auto t0 = std::chrono::steady_clock::now();
  {
    ImageryStore s(path.string(), ImageryStore::Mode::kCreate);
    ImageryStore::Batch b(s, 1000);
    Eigen::Vector3d p(u(rng), u(rng), 0);
    double heading = h(rng);
    for (long i = 0; i < n; ++i) {
      if (i % 500 == 0) {
        p = Eigen::Vector3d(u(rng), u(rng), 0);
        heading = h(rng);
      }
      p += 2.0 * Eigen::Vector3d(std::sin(heading * M_PI / 180), std::cos(heading * M_PI / 180), 0);
      const LatLon ll = enu.toGeo(p);
      StoredView v;
      v.lat_deg = ll.lat_deg;
      v.lon_deg = ll.lon_deg;
      v.heading_deg = heading;
      v.fov_deg = 75;
      v.width = 64;
      v.height = 48;
      v.source = "bench";
      v.source_key = std::to_string(i);
      v.jpeg = jpeg;
      b.add(v);
      pos.push_back(p);
    }
    b.commit();
  }
  const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("build: %ld views in %.2f s = %.0f views/s (batches of 1000, WAL)\n", n, build_s, n / build_s);

  const StoreViewSource src(path.string());
  std::vector<double> ms;
  std::uniform_int_distribution<long> pick(0, n - 1);
  std::normal_distribution<double> noise(0, 5);
  int found = 0;
  for (int q = 0; q < 2000; ++q) {
    const Eigen::Vector3d p = pos[static_cast<std::size_t>(pick(rng))] + Eigen::Vector3d(noise(rng), noise(rng), 0);
    const LatLon ll = enu.toGeo(p);
    ViewRequest r;
    r.lat_deg = ll.lat_deg;
    r.lon_deg = ll.lon_deg;
    r.heading_deg = h(rng);
    const auto a = std::chrono::steady_clock::now();
    std::string why;
    found += src.nearest(r, &why) ? 1 : 0;
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
  }
  std::sort(ms.begin(), ms.end());
  std::printf("nearest-view query among %ld views: median %.3f ms, p95 %.3f ms, max %.3f ms (%d/2000 found a view)\n",
              n, ms[ms.size() / 2], ms[ms.size() * 95 / 100], ms.back(), found);
  if (argc <= 2) {
    fs::remove(path);
    fs::remove(path.string() + "-wal");
    fs::remove(path.string() + "-shm");
  }
  return 0;
}
