#include "pipeline/display_sink.h"

#include <xcb/xcb.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <opencv2/highgui.hpp>
#include <opencv2/imgproc.hpp>

#include "core/time.h"
#include "pipeline/pipeline.h"

namespace sd {

std::string displayLine(const DisplayInfo& info) {
  char fps[32];
  if (info.fps > 0) {
    std::snprintf(fps, sizeof fps, "%.1f fps", info.fps);
  } else {
    std::snprintf(fps, sizeof fps, "-- fps");
  }
  char line[160];
  std::snprintf(line, sizeof line, "frame %llu | %.1f ms end to end | %s | overlay: %s",
                static_cast<unsigned long long>(info.frame), info.end_to_end_ms, fps, info.source.c_str());
  return line;
}

cv::Mat composeDisplayImage(const cv::Mat& overlay, const DisplayInfo& info) {
  CV_Assert(!overlay.empty() && overlay.type() == CV_8UC3);
  const int face = cv::FONT_HERSHEY_SIMPLEX;
  // One size for a frame width, from the longest line expected (the window keeps its size from frame to
  // frame): as large as fits, up to the size that reads well on a 1280-pixel frame.
  static const std::string longest = displayLine({999999, 9999.9, 99.9, "relocalized"});
  int baseline = 0;
  const cv::Size at_one = cv::getTextSize(longest, face, 1.0, 1, &baseline);
  const double scale = std::min(0.8, (overlay.cols - 12.0) / at_one.width);
  const cv::Size text = cv::getTextSize(longest, face, scale, 1, &baseline);
  const int band = text.height + baseline + 10;
  cv::Mat out(overlay.rows + band, overlay.cols, CV_8UC3, cv::Scalar::all(0));
  overlay.copyTo(out.rowRange(0, overlay.rows));
  cv::putText(out, displayLine(info), cv::Point(6, overlay.rows + 5 + text.height), face, scale,
              cv::Scalar::all(255), 1, cv::LINE_AA);
  return out;
}

std::string displayUnavailable() {
  const char* display = std::getenv("DISPLAY");
  if (display == nullptr || *display == '\0') {
    const char* wayland = std::getenv("WAYLAND_DISPLAY");
    if (wayland != nullptr && *wayland != '\0')
      return "--display: WAYLAND_DISPLAY is set but DISPLAY is not; the window (OpenCV highgui on Qt 5, X11) "
             "needs an X server or XWayland";
    return "--display: no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set)";
  }
  // What Qt's xcb platform does first; when it fails there, Qt aborts the process.
  xcb_connection_t* c = xcb_connect(display, nullptr);
  const int err = xcb_connection_has_error(c);
  xcb_disconnect(c);
  if (err == 0) return {};
  const char* why = err == XCB_CONN_CLOSED_PARSE_ERR        ? "not a display name"
                    : err == XCB_CONN_CLOSED_INVALID_SCREEN ? "no such screen"
                                                            : "no X server there, or access refused";
  return std::string("--display: cannot connect to the X server of DISPLAY=") + display + " (" + why + ")";
}

DisplaySink::DisplaySink(std::atomic<bool>* stop, std::string title) : stop_(stop), title_(std::move(title)) {
  if (const std::string why = displayUnavailable(); !why.empty()) throw std::runtime_error(why);
  static std::atomic<bool> opened_once{false};
  if (opened_once.exchange(true)) throw std::runtime_error("--display: one window per process");
  std::promise<std::string> opened;
  std::future<std::string> result = opened.get_future();
  gui_ = std::thread([this, p = std::move(opened)]() mutable { loop(p); });
  const std::string error = result.get();
  if (!error.empty()) {
    gui_.join();
    throw std::runtime_error(error);
  }
}

DisplaySink::~DisplaySink() { close(); }

void DisplaySink::offer(const FrameJob& job) {
  if (job.overlay.empty() || !job.frame) return;
  const Nanos now = steadyNowNs();
  const std::int64_t n = offered_.fetch_add(1);  // this frame's index among the offered
  offer_ns_[n % kRateWindow] = now;
  DisplayInfo info;
  info.frame = job.frame->seq;
  if (auto it = job.latency_ms.find("end_to_end"); it != job.latency_ms.end())
    info.end_to_end_ms = it->second;
  const std::int64_t count = std::min<std::int64_t>(n + 1, kRateWindow);
  const Nanos oldest = offer_ns_[(n + 1 - count) % kRateWindow];
  if (count >= 2 && now > oldest) info.fps = (count - 1) / nsToS(now - oldest);
  info.source = toString(job.source);
  std::lock_guard<std::mutex> lock(mu_);
  pending_ = Pending{job.overlay, std::move(info)};  // a frame still waiting is dropped: the newest wins
}

void DisplaySink::close() {
  if (!gui_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mu_);
    closing_ = true;
  }
  gui_.join();
}

void DisplaySink::end(const char* why) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ended_by_ = why;
  }
  std::fprintf(stderr, "display: %s: stopping the run\n", why);
  if (stop_) stop_->store(true);
}

void DisplaySink::loop(std::promise<std::string>& opened) {
  try {
    cv::namedWindow(title_, cv::WINDOW_AUTOSIZE | cv::WINDOW_GUI_NORMAL);
  } catch (const cv::Exception& e) {
    opened.set_value("--display: cannot open a window: " + e.err);
    return;
  }
  opened.set_value({});
  // Closed by its title bar: Qt hides the window (imshow would show it again, so this is checked first).
  auto closed = [&] { return cv::getWindowProperty(title_, cv::WND_PROP_VISIBLE) <= 0; };
  try {
    for (;;) {
      std::optional<Pending> p;
      bool closing = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        p.swap(pending_);
        closing = closing_;
      }
      if (p) {
        if (closed()) {
          end("window closed");
          break;
        }
        cv::imshow(title_, composeDisplayImage(p->overlay, p->info));
        ++shown_;
      } else if (closing) {
        break;  // every frame offered before close() has been taken
      }
      // waitKey runs the window's events; it also paces this loop while no frame waits
      const int key = cv::waitKey(p ? 1 : 10);
      if (key == 'q' || key == 'Q' || key == 27) {
        end(key == 27 ? "Esc pressed" : "q pressed");
        break;
      }
      if (closed()) {
        end("window closed");
        break;
      }
    }
  } catch (const cv::Exception& e) {
    std::fprintf(stderr, "display: %s; the run goes on without the window\n", e.err.c_str());
  }
  cv::destroyWindow(title_);
  cv::waitKey(1);
}

nlohmann::json DisplaySink::json() const {
  const std::int64_t offered = offered_.load(), shown = shown_.load();
  std::lock_guard<std::mutex> lock(mu_);
  return {{"frames_offered", offered},
          {"frames_shown", shown},
          {"frames_dropped", offered - shown},
          {"ended_by", ended_by_}};
}

}  // namespace sd
