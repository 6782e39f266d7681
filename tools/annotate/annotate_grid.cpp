// Helper for hand-annotating lane polylines on real frames (tests/data/real_lanes/README.md).
// It never finds lines itself: it only draws a labelled pixel grid on a (cropped, enlarged) image so a person
// can read positions off it, and draws the person's polylines back onto the image to check them.
//
//   annotate_grid grid    SRC OUT.png [x y w h scale step]
//   annotate_grid overlay SRC JSON KEY OUT.png [x y w h scale step]
//   annotate_grid strips  SRC JSON|- KEY OUT.png W scale ROW:X0 ...
// `strips` stacks, for each ROW, the pixels X0..X0+W-1 of rows ROW-1..ROW+1, enlarged `scale` times, with a
// tick every pixel and a labelled line every 5, so the paint's edges on that row can be read to a pixel; with
// a JSON it marks where the person's polylines cross that row (red), to check them. SRC is an image file or
// VIDEO#N (frame N of a video, decoded by OpenCV as the tests do). KEY is the frame index or file name of the
// JSON entry. Grid labels are original-image pixel coordinates.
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

// Where the polylines of one JSON entry cross image row y (linear interpolation between vertices).
static std::vector<double> crossings(const nlohmann::json& frame, double y) {
  std::vector<double> xs;
  for (const auto& l : frame["lines"]) {
    const auto& p = l["points"];
    for (size_t i = 1; i < p.size(); ++i) {
      const double x0 = p[i - 1][0].get<double>(), y0 = p[i - 1][1].get<double>();
      const double x1 = p[i][0].get<double>(), y1 = p[i][1].get<double>();
      if ((y - y0) * (y - y1) > 0 || y0 == y1) continue;
      xs.push_back(x0 + (y - y0) / (y1 - y0) * (x1 - x0));
      break;
    }
  }
  return xs;
}

static nlohmann::json findEntry(const std::string& json_path, const std::string& key) {
  std::ifstream in(json_path);
  const auto j = nlohmann::json::parse(in);
  for (const auto& f : j["frames"]) {
    const std::string k =
        f.contains("frame") ? std::to_string(f["frame"].get<int>()) : f["file"].get<std::string>();
    if (k == key) return f;
  }
  return {};
}

static int strips(const cv::Mat& img, int argc, char** argv) {
  const std::string json_path = argv[3], key = argv[4], out = argv[5];
  const int W = std::stoi(argv[6]);
  const int s = std::stoi(argv[7]);
  nlohmann::json frame;
  if (json_path != "-") frame = findEntry(json_path, key);
  std::vector<cv::Mat> rows;
  for (int a = 8; a < argc; ++a) {
    const std::string arg = argv[a];
    const int row = std::stoi(arg.substr(0, arg.find(':')));
    const int x0 = std::clamp(std::stoi(arg.substr(arg.find(':') + 1)), 0, img.cols - W);
    cv::Mat strip;
    cv::resize(img(cv::Rect(x0, std::clamp(row - 1, 0, img.rows - 3), W, 3)), strip, {}, s, s,
               cv::INTER_NEAREST);
    cv::Mat band(strip.rows + 16, 60 + strip.cols, CV_8UC3, cv::Scalar(40, 40, 40));
    strip.copyTo(band(cv::Rect(60, 16, strip.cols, strip.rows)));
    cv::putText(band, "y" + std::to_string(row), {2, 16 + strip.rows / 2 + 5}, cv::FONT_HERSHEY_PLAIN, 1.0,
                {0, 255, 255}, 1);
    for (int x = x0; x < x0 + W; ++x) {
      const int sx = 60 + (x - x0) * s;
      const bool major = x % 5 == 0;
      cv::line(band, {sx, major ? 0 : 10}, {sx, major ? band.rows - 1 : 16}, {0, 255, 255}, 1);
      if (x % 10 == 0)
        cv::putText(band, std::to_string(x), {sx + 2, 10}, cv::FONT_HERSHEY_PLAIN, 0.8, {0, 255, 255}, 1);
    }
    // the middle row of the three is ROW itself; mark it with short ticks at the sides
    cv::line(band, {56, 16 + s + s / 2}, {59, 16 + s + s / 2}, {0, 255, 255}, 2);
    if (!frame.is_null())
      for (double x : crossings(frame, row)) {
        if (x < x0 || x >= x0 + W) continue;
        const int sx = 60 + cvRound((x - x0 + 0.5) * s);
        cv::line(band, {sx, 16}, {sx, band.rows - 1}, {0, 0, 255}, 2);
      }
    rows.push_back(band);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  cv::imwrite(out, sheet);
  return 0;
}

int main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "strips") {
    if (argc < 9) {
      std::cerr << "usage: annotate_grid strips SRC JSON|- KEY OUT.png W scale ROW:X0 ...\n";
      return 2;
    }
    const cv::Mat img = load(argv[2]);
    if (img.empty()) {
      std::cerr << "cannot read " << argv[2] << "\n";
      return 1;
    }
    return strips(img, argc, argv);
  }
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
      const std::string k =
          f.contains("frame") ? std::to_string(f["frame"].get<int>()) : f["file"].get<std::string>();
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
