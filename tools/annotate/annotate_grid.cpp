// Helper for hand-annotating lane polylines on real frames (tests/data/real_lanes/README.md).
// It never finds lines itself: it only draws a labelled pixel grid on a (cropped, enlarged) image so a person
// can read positions off it, and draws the person's polylines back onto the image to check them.
//
//   annotate_grid grid    SRC OUT.png [x y w h scale step]
//   annotate_grid overlay SRC JSON KEY OUT.png [x y w h scale step]
// SRC is an image file or VIDEO#N (frame N of a video, decoded by OpenCV as the tests do). KEY is the frame
// index or file name of the JSON entry. Grid labels are original-image pixel coordinates.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>

static cv::Mat load(const std::string& src) {
  const auto hash = src.rfind('#');
  if (hash == std::string::npos) return cv::imread(src);
  cv::VideoCapture cap(src.substr(0, hash), cv::CAP_FFMPEG);
  const int n = std::stoi(src.substr(hash + 1));
  cv::Mat f;
  for (int i = 0; i <= n; ++i)
    if (!cap.read(f)) return {};
  return f.clone();
}

int main(int argc, char** argv) {
  if (argc < 4) {
    std::cerr << "usage: see the comment at the top of annotate_grid.cpp\n";
    return 2;
  }
  const std::string mode = argv[1];
  cv::Mat img = load(argv[2]);
  if (img.empty()) {
    std::cerr << "cannot read " << argv[2] << "\n";
    return 1;
  }
  int a = 3;
  std::string json_path, key;
  if (mode == "overlay") {
    json_path = argv[a++];
    key = argv[a++];
  }
  const std::string out = argv[a++];
  int x = 0, y = 0, w = img.cols, h = img.rows, step = 20;
  double scale = 1;
  if (argc >= a + 5) {
    x = std::stoi(argv[a]);
    y = std::stoi(argv[a + 1]);
    w = std::stoi(argv[a + 2]);
    h = std::stoi(argv[a + 3]);
    scale = std::stod(argv[a + 4]);
    if (argc >= a + 6) step = std::stoi(argv[a + 5]);
  }
  x = std::clamp(x, 0, img.cols - 1);
  y = std::clamp(y, 0, img.rows - 1);
  w = std::min(w, img.cols - x);
  h = std::min(h, img.rows - y);
  cv::Mat crop;
  cv::resize(img(cv::Rect(x, y, w, h)), crop, {}, scale, scale, cv::INTER_NEAREST);
  auto P = [&](double px, double py) { return cv::Point2d((px - x + 0.5) * scale, (py - y + 0.5) * scale); };
  // Grid: every `step` original pixels, labels in original coordinates; minor ticks at step/2.
  for (int gx = (x / step) * step; gx < x + w; gx += step) {
    if (gx < x) continue;
    const int sx = static_cast<int>(P(gx, 0).x);
    cv::line(crop, {sx, 0}, {sx, crop.rows - 1}, {0, 255, 255}, 1);
    cv::putText(crop, std::to_string(gx), {sx + 2, 12}, cv::FONT_HERSHEY_PLAIN, 0.9, {0, 0, 0}, 3);
    cv::putText(crop, std::to_string(gx), {sx + 2, 12}, cv::FONT_HERSHEY_PLAIN, 0.9, {0, 255, 255}, 1);
  }
  for (int gy = (y / step) * step; gy < y + h; gy += step) {
    if (gy < y) continue;
    const int sy = static_cast<int>(P(0, gy).y);
    cv::line(crop, {0, sy}, {crop.cols - 1, sy}, {0, 255, 255}, 1);
    cv::putText(crop, std::to_string(gy), {2, sy - 2}, cv::FONT_HERSHEY_PLAIN, 0.9, {0, 0, 0}, 3);
    cv::putText(crop, std::to_string(gy), {2, sy - 2}, cv::FONT_HERSHEY_PLAIN, 0.9, {0, 255, 255}, 1);
  }
  if (mode == "overlay") {
    std::ifstream in(json_path);
    const auto j = nlohmann::json::parse(in);
    bool found = false;
    for (const auto& f : j["frames"]) {
      const std::string k = f.contains("frame") ? std::to_string(f["frame"].get<int>()) : f["file"].get<std::string>();
      if (k != key) continue;
      found = true;
      for (const auto& l : f["lines"]) {
        const cv::Scalar c = l["color"] == "yellow" ? cv::Scalar(255, 0, 255) : cv::Scalar(0, 0, 255);
        std::vector<cv::Point> pts;
        for (const auto& p : l["points"]) {
          const auto q = P(p[0].get<double>(), p[1].get<double>());
          pts.emplace_back(cvRound(q.x), cvRound(q.y));
        }
        cv::polylines(crop, pts, false, c, 1, cv::LINE_AA);
        for (const auto& q : pts) cv::circle(crop, q, 2, c, -1);
      }
    }
    if (!found) {
      std::cerr << "no entry " << key << " in " << json_path << "\n";
      return 1;
    }
  }
  cv::imwrite(out, crop);
  return 0;
}
