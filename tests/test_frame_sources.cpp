// Frame sources (video file, image folder) and the overlay video writer, on the real clips of ../shared/data.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/csv.h"
#include "io/image_folder_source.h"
#include "io/looped_recording.h"
#include "io/video_frame_source.h"
#include "io/video_writer.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct ClipCase {
  const char* video;
  const char* times;
  std::size_t frames;
  cv::Size size;
};

const ClipCase kClips[] = {
    {"udacity-lanelines/test_videos/solidWhiteRight.mp4",
     "udacity-lanelines/test_videos/solidWhiteRight.frame_times.csv",
     221,
     {960, 540}},
    {"gopro-max/max-heromode.mp4", "gopro-max/max-heromode.frame_times.csv", 315, {848, 480}},
};

using test::errorOf;

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream o(p, std::ios::binary);
  o << text;
}

std::string readText(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST_CASE("video source: real clips with their frame times CSV") {
  for (const auto& clip : kClips) {
    const std::string name = clip.video;
    CAPTURE(name);
    const std::string video = test::dataPath(clip.video);
    const std::string times_csv = test::dataPath(clip.times);
    const std::vector<double> times = readFrameTimesCsv(times_csv);
    REQUIRE(times.size() == clip.frames);

    VideoFrameSource src(video, times_csv);
    CHECK(src.frameCount() == static_cast<std::int64_t>(clip.frames));
    CHECK(src.size() == clip.size);
    // The rate the frame times give (these clips are constant-rate: the container's within 1 %).
    REQUIRE(src.frameRate().has_value());
    CHECK(*src.frameRate() == doctest::Approx(VideoFrameSource(video).fps()).epsilon(0.01));
    std::size_t n = 0;
    Nanos last_media = -1, last_capture = 0;
    while (auto f = src.next()) {
      const Frame& fr = **f;
      REQUIRE(fr.seq == n);
      REQUIRE(fr.t_media_ns == sToNs(times[n]));
      REQUIRE(fr.t_media_ns > last_media);
      REQUIRE(fr.t_capture_ns >= last_capture);
      REQUIRE(fr.image.type() == CV_8UC3);
      REQUIRE(fr.image.size() == clip.size);
      last_media = fr.t_media_ns;
      last_capture = fr.t_capture_ns;
      ++n;
    }
    CHECK(src.lastError() == "");
    CHECK(n == clip.frames);
    CHECK(src.read().status == FrameStatus::kEnd);  // the end repeats
  }
}

TEST_CASE("frameRateFromTimes: one over the median interval, robust to a gap, none from too few times") {
  const double dt = 1.0 / 15;
  CHECK(*frameRateFromTimes({0, dt, 2 * dt, 3 * dt, 3 * dt + 1.0, 4 * dt + 1.0}) == doctest::Approx(15.0));
  CHECK_FALSE(frameRateFromTimes({}).has_value());
  CHECK_FALSE(frameRateFromTimes({0.5}).has_value());
  CHECK_FALSE(frameRateFromTimes({1, 1, 1}).has_value());
}

TEST_CASE("video source: container time stamps match the ffprobe frame times") {
  for (const auto& clip : kClips) {
    const std::string name = clip.video;
    CAPTURE(name);
    const std::vector<double> times = readFrameTimesCsv(test::dataPath(clip.times));
    VideoFrameSource src(test::dataPath(clip.video));
    std::size_t n = 0;
    double max_err_ms = 0;
    while (auto f = src.next()) {
      REQUIRE(n < times.size());
      max_err_ms = std::max(max_err_ms, std::abs(nsToMs((*f)->t_media_ns) - times[n] * 1e3));
      ++n;
    }
    CHECK(src.lastError() == "");
    CHECK(n == clip.frames);
    MESSAGE(name << ": max |CAP_PROP_POS_MSEC - pts_time_s| = " << max_err_ms << " ms over " << n
                 << " frames");
    // Measured 1e-12 ms (solidWhiteRight) and 0.00033 ms (GoPro): POS_MSEC is the frame's PTS.
    CHECK(max_err_ms < 0.01);
  }
}

TEST_CASE("video source: the rewind at opening changes no pixels (GoPro clip)") {
  // A plain cv::VideoCapture stops after 29 frames of this clip (see VideoFrameSource); up to there both must
  // give the same pixels and time stamps.
  const std::string video = test::dataPath("gopro-max/max-heromode.mp4");
  cv::VideoCapture plain(video, cv::CAP_FFMPEG);
  REQUIRE(plain.isOpened());
  VideoFrameSource src(video);
  int n = 0;
  cv::Mat img;
  while (plain.read(img)) {
    auto f = src.next();
    REQUIRE(f);
    CHECK((*f)->t_media_ns == msToNs(plain.get(cv::CAP_PROP_POS_MSEC)));
    REQUIRE(cv::norm((*f)->image, img, cv::NORM_INF) == 0.0);
    ++n;
  }
  MESSAGE("plain cv::VideoCapture read " << n << " of 315 frames of max-heromode.mp4");
  CHECK(n >= 29);
  int rest = 0;
  while (src.next()) ++rest;
  CHECK(src.lastError() == "");
  CHECK(n + rest == 315);
}

TEST_CASE("video source: errors name the file") {
  const std::string video = test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4");
  const std::string times_csv =
      test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.frame_times.csv");
  const fs::path dir = test::tempDir("frame-sources");

  const std::string missing = (dir / "nope.mp4").string();
  CHECK(errorOf([&] { VideoFrameSource s(missing); }).find(missing) != std::string::npos);

  const std::string missing_csv = (dir / "nope.csv").string();
  CHECK(errorOf([&] { VideoFrameSource s(video, missing_csv); }).find(missing_csv) != std::string::npos);

  // A corrupt cell: file, line and column (by number and name) are named.
  std::string text = readText(times_csv);
  const auto pos = text.find("\n4,0.160000");
  REQUIRE(pos != std::string::npos);
  text.replace(pos, 11, "\n4,0.16x000");
  const fs::path corrupt = dir / "corrupt.csv";
  writeText(corrupt, text);
  const std::string e1 = errorOf([&] { VideoFrameSource s(video, corrupt.string()); });
  CHECK(e1.find(corrupt.string() + ":6:2 (pts_time_s)") != std::string::npos);
  CHECK(e1.find("0.16x000") != std::string::npos);

  // One row short: both counts and both files named.
  std::string shorter = readText(times_csv);
  shorter.erase(shorter.rfind("220,"));
  const fs::path short_csv = dir / "short.csv";
  writeText(short_csv, shorter);
  const std::string e2 = errorOf([&] { VideoFrameSource s(video, short_csv.string()); });
  CHECK(e2.find(short_csv.string()) != std::string::npos);
  CHECK(e2.find("220 frame rows") != std::string::npos);
  CHECK(e2.find("221 frames") != std::string::npos);

  // Frame indices that skip.
  std::string skip = readText(times_csv);
  skip.replace(skip.find("\n7,"), 3, "\n8,");
  const fs::path skip_csv = dir / "skip.csv";
  writeText(skip_csv, skip);
  CHECK(errorOf([&] { VideoFrameSource s(video, skip_csv.string()); }).find(skip_csv.string() + ":9:1") !=
        std::string::npos);

  // Bytes that are no video.
  const fs::path junk = dir / "junk.mp4";
  writeText(junk, std::string(5000, 'x'));
  CHECK(errorOf([&] { VideoFrameSource s(junk.string()); }).find(junk.string()) != std::string::npos);
}

TEST_CASE("image folder source: both CSV layouts, same pixels and times as the video") {
  const std::string video = test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4");
  const std::string times_csv =
      test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.frame_times.csv");
  const fs::path dir = test::tempDir("image-folder");
  const int kFrames = 12;

  // The folder is made by the project's own code: frames of the real clip written as PNG (lossless).
  std::vector<cv::Mat> ref;
  std::vector<Nanos> ref_t;
  {
    VideoFrameSource src(video, times_csv);
    for (int i = 0; i < kFrames; ++i) {
      auto f = src.next();
      REQUIRE(f);
      ref.push_back((*f)->image);
      ref_t.push_back((*f)->t_media_ns);
    }
  }
  fs::create_directories(dir / "indexed");
  fs::create_directories(dir / "listed");
  std::string indexed = "frame_index,pts_time_s\n", listed = "file,t_s\n";
  for (int i = 0; i < kFrames; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.png", i + 1);  // ffmpeg's %06d numbering starts at 1
    REQUIRE(cv::imwrite((dir / "indexed" / name).string(), ref[static_cast<std::size_t>(i)]));
    indexed += std::to_string(i) + "," + std::to_string(nsToS(ref_t[static_cast<std::size_t>(i)])) + "\n";
    // Names that sort against the playback order: the listed layout must follow the CSV, not the names.
    const std::string lname = "f" + std::to_string(kFrames - i) + ".png";
    REQUIRE(cv::imwrite((dir / "listed" / lname).string(), ref[static_cast<std::size_t>(i)]));
    listed += lname + "," + std::to_string(nsToS(ref_t[static_cast<std::size_t>(i)])) + "\n";
  }
  writeText(dir / "indexed.csv", indexed);
  writeText(dir / "listed.csv", listed);

  for (const char* layout : {"indexed", "listed"}) {
    CAPTURE(layout);
    ImageFolderSource src((dir / layout).string(), (dir / (std::string(layout) + ".csv")).string());
    CHECK(src.frameCount() == kFrames);
    int n = 0;
    while (auto f = src.next()) {
      const auto i = static_cast<std::size_t>(n);
      REQUIRE((*f)->seq == i);
      CHECK((*f)->t_media_ns == ref_t[i]);
      REQUIRE((*f)->image.size() == ref[i].size());
      CHECK(cv::norm((*f)->image, ref[i], cv::NORM_INF) == 0.0);
      ++n;
    }
    CHECK(src.lastError() == "");
    CHECK(n == kFrames);
  }

  // A listed file that does not exist, and a folder whose image count disagrees with the rows.
  writeText(dir / "bad_listed.csv", "file,t_s\nf1.png,0.0\nmissing.png,0.04\n");
  const std::string e1 =
      errorOf([&] { ImageFolderSource s((dir / "listed").string(), (dir / "bad_listed.csv").string()); });
  CHECK(e1.find((dir / "bad_listed.csv").string() + ":3:1 (file)") != std::string::npos);
  CHECK(e1.find("missing.png") != std::string::npos);
  writeText(dir / "few.csv", "frame_index,pts_time_s\n0,0.0\n1,0.04\n");
  const std::string e2 =
      errorOf([&] { ImageFolderSource s((dir / "indexed").string(), (dir / "few.csv").string()); });
  CHECK(e2.find("2 frame rows") != std::string::npos);
  CHECK(e2.find(std::to_string(kFrames) + " images") != std::string::npos);

  // An undecodable image is a stream error naming the image, not an exception.
  writeText(dir / "listed" / "f0.png", "not a png");
  writeText(dir / "broken.csv", "file,t_s\nf1.png,0.0\nf0.png,0.04\n");
  ImageFolderSource broken((dir / "listed").string(), (dir / "broken.csv").string());
  CHECK(broken.read().status == FrameStatus::kFrame);
  const FrameRead r = broken.read();
  CHECK(r.status == FrameStatus::kError);
  CHECK(r.error.find("f0.png") != std::string::npos);
  CHECK(broken.read().status == FrameStatus::kError);
}

TEST_CASE("video writer: mp4 round trip through the video source") {
  const fs::path dir = test::tempDir("video-writer");
  const std::string out = (dir / "overlay.mp4").string();
  const cv::Size size(320, 240);
  const int kFrames = 25;
  std::string codec;
  {
    VideoWriter w(out, 25.0, size);
    codec = w.fourcc();
    for (int i = 0; i < kFrames; ++i) {
      cv::Mat img(size, CV_8UC3, cv::Scalar(40, 80, 120));
      cv::circle(img, {20 + 10 * i, 120}, 15, cv::Scalar(255, 255, 255), -1);
      REQUIRE(w.write(img));
    }
    CHECK_FALSE(w.write(cv::Mat(100, 100, CV_8UC3)));  // wrong size: refused, named
    CHECK(w.error().find(out) != std::string::npos);
    CHECK(w.framesWritten() == kFrames);
  }
  MESSAGE("video writer opened codec " << codec);
  VideoFrameSource back(out);
  CHECK(back.size() == size);
  int n = 0;
  double mean_err = 0;
  Nanos last_t = -1;
  while (auto f = back.next()) {
    CHECK((*f)->t_media_ns > last_t);
    last_t = (*f)->t_media_ns;
    cv::Mat img(size, CV_8UC3, cv::Scalar(40, 80, 120));
    cv::circle(img, {20 + 10 * n, 120}, 15, cv::Scalar(255, 255, 255), -1);
    mean_err += cv::norm((*f)->image, img, cv::NORM_L1) / static_cast<double>(size.area() * 3);
    ++n;
  }
  CHECK(back.lastError() == "");
  CHECK(n == kFrames);
  MESSAGE(back.estimatedTimestamps() << " container time stamps continued at the nominal rate");
  CHECK(last_t == msToNs(40.0 * (kFrames - 1)));  // the continued stamps land on the true 25 fps grid
  mean_err /= std::max(1, n);
  MESSAGE("mean absolute pixel error after encoding: " << mean_err);
  CHECK(mean_err < 3.0);  // lossy codec, but the content is there

  const std::string bad = (dir / "no-such-dir" / "x.mp4").string();
  CHECK(errorOf([&] { VideoWriter w(bad, 25.0, size); }).find(bad) != std::string::npos);
  const std::string e = errorOf([&] { VideoWriter w((dir / "x.mp4").string(), 25.0, size, {"zzzz"}); });
  CHECK(e.find("zzzz") != std::string::npos);
  CHECK(e.find((dir / "x.mp4").string()) != std::string::npos);

  // The fallback codec on its own, for machines whose FFMPEG has no H.264 encoder.
  const std::string fallback = (dir / "mp4v.mp4").string();
  {
    VideoWriter w(fallback, 25.0, size, {"mp4v"});
    CHECK(w.fourcc() == "mp4v");
    for (int i = 0; i < 5; ++i) REQUIRE(w.write(cv::Mat(size, CV_8UC3, cv::Scalar(0, 0, 255))));
  }
  VideoFrameSource back2(fallback);
  int n2 = 0;
  while (back2.next()) ++n2;
  CHECK(n2 == 5);
}

namespace {
// Three 2x2 frames stamped 10.0, 10.1, 10.2 s.
class ThreeFrames : public FrameSource {
 public:
  FrameRead read() override {
    if (n_ == 3) return FrameRead::end();
    auto f = std::make_shared<Frame>();
    f->seq = n_;
    f->t_media_ns = sToNs(10.0 + 0.1 * n_);
    f->image = cv::Mat(2, 2, CV_8UC3, cv::Scalar(n_, 0, 0));
    ++n_;
    return FrameRead::ok(std::move(f));
  }
  std::optional<std::int64_t> frameCount() const override { return 3; }
  std::optional<double> frameRate() const override { return 10.0; }
  std::string describe() const override { return "three frames"; }

 private:
  std::uint64_t n_ = 0;
};
}  // namespace

TEST_CASE("looped recording: passes end to end, time and sequence ids running on, samples shifted alike") {
  const double period = loopPeriodS(10.0, 10.2, 10.0);
  CHECK(period == doctest::Approx(0.3));
  int opened = 0;
  LoopedFrameSource src(
      [&] {
        ++opened;
        return std::make_unique<ThreeFrames>();
      },
      3, period);
  CHECK(src.frameCount() == 9);
  CHECK(src.frameRate() == 10.0);
  std::vector<Nanos> t;
  std::uint64_t seq = 0;
  while (auto f = src.next()) {
    CHECK((*f)->seq == seq++);
    CHECK(static_cast<std::uint64_t>((*f)->image.at<cv::Vec3b>(0, 0)[0]) ==
          (seq - 1) % 3);  // pass k shows the recording's frames again
    t.push_back((*f)->t_media_ns);
  }
  CHECK(src.lastError() == "");
  CHECK(opened == 3);
  REQUIRE(t.size() == 9);
  for (size_t i = 0; i < t.size(); ++i) CHECK(t[i] == sToNs(10.0 + 0.1 * static_cast<double>(i)));
  CHECK(src.read().status == FrameStatus::kEnd);

  // A pass that cannot be opened ends the run with the reason, not as a normal end.
  int calls = 0;
  LoopedFrameSource broken(
      [&]() -> std::unique_ptr<FrameSource> {
        if (calls++ > 0) throw std::runtime_error("clip.mp4: cannot open");
        return std::make_unique<ThreeFrames>();
      },
      2, period);
  int frames = 0;
  while (broken.next()) ++frames;
  CHECK(frames == 3);
  CHECK(broken.lastError() == "looped recording: pass 2: clip.mp4: cannot open");
  CHECK_THROWS_WITH_AS(LoopedFrameSource([] { return std::make_unique<ThreeFrames>(); }, 0, period),
                       "looped recording: passes must be >= 1, got 0", std::invalid_argument);

  // Fixes: pass 0 keeps those before the recording; later passes those within it, shifted; the last pass
  // keeps those after it. Times keep increasing.
  PoseLog log;
  for (double ts : {9.5, 10.0, 10.15, 10.29, 10.5}) {
    PoseSample p;
    p.t_s = ts;
    log.samples.push_back(p);
  }
  const PoseLog looped = loopPoseLog(log, 3, 10.0, period);
  std::vector<double> lt;
  for (const auto& p : looped.samples) lt.push_back(p.t_s);
  const std::vector<double> want = {9.5, 10.0, 10.15, 10.29, 10.3, 10.45, 10.59, 10.6, 10.75, 10.89, 11.1};
  REQUIRE(lt.size() == want.size());
  for (size_t i = 0; i < lt.size(); ++i) CHECK(lt[i] == doctest::Approx(want[i]));
  ImuLog imu;
  imu.samples = {{10.0, 1.0, 2.0}, {10.2, 3.0, 4.0}};
  const ImuLog li = loopImuLog(imu, 2, 10.0, period);
  REQUIRE(li.samples.size() == 4);
  CHECK(li.samples[3].t_s == doctest::Approx(10.5));
  CHECK(li.samples[3].pitch_deg == 3.0);
}
