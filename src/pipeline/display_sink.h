#pragma once
// `--display` (run, replay): the rendered frames in a window, a sink of the pipeline beside frames.jsonl and
// overlay.mp4 (RunSinks hands it every rendered frame). The frame path never waits for it: offer() puts the
// frame in a one-slot hand-off (the newest wins; one replaced before the window took it is counted as
// dropped), and a GUI thread of its own makes every highgui call (window, imshow, waitKey). q or Esc in the
// window, or closing it, sets the run's stop flag: the run ends as on SIGINT (outputs flushed, summary
// written).
//
// highgui is Qt 5 here, on X11 (xcb), and Qt aborts the process when it cannot connect to a display. So the
// constructor first checks DISPLAY and connects to that X server itself (Wayland sessions: through XWayland),
// and throws one line saying why when there is none, before any frame is read. One window per process: Qt's
// application object stays bound to the first GUI thread.
#include <atomic>
#include <cstdint>
#include <future>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <thread>

namespace sd {

struct FrameJob;

/// What the line under the image says about a frame.
struct DisplayInfo {
  std::uint64_t frame = 0;   ///< the frame's number
  double end_to_end_ms = 0;  ///< its latency, capture to rendered (latency_ms "end_to_end")
  double fps = 0;            ///< frames rendered per second, over the last ones offered (0: not known yet)
  std::string source;        ///< where its overlay comes from (frames.jsonl "source")
};

/// The latency line: "frame 12 | 41.7 ms end to end | 14.9 fps | overlay: tracked".
std::string displayLine(const DisplayInfo& info);

/// The image the window shows: the overlay (BGR8) unchanged in the top rows, a black band under it with the
/// latency line in white. Pure: no window involved.
cv::Mat composeDisplayImage(const cv::Mat& overlay, const DisplayInfo& info);

/// Why no window can be opened here (empty when one can): DISPLAY unset, or its X server unreachable.
std::string displayUnavailable();

class DisplaySink {
 public:
  /// Opens the window; throws one line when it cannot. `stop` is the run's stop flag (the SIGINT one).
  explicit DisplaySink(std::atomic<bool>* stop, std::string title = "SafeDrive");
  ~DisplaySink();
  DisplaySink(const DisplaySink&) = delete;
  DisplaySink& operator=(const DisplaySink&) = delete;

  /// A rendered frame (from the render stage). Never blocks on the window, never throws.
  void offer(const FrameJob& job);
  /// Shows the frame still waiting (when the window is open), closes the window, ends the GUI thread.
  void close();

  /// summary.json "display": frames_offered, frames_shown, frames_dropped, ended_by.
  nlohmann::json json() const;
  std::int64_t shown() const { return shown_.load(); }

 private:
  struct Pending {
    cv::Mat overlay;
    DisplayInfo info;
  };
  void loop(std::promise<std::string>& opened);
  void end(const char* why);  // the window asked the run to stop

  std::atomic<bool>* stop_;
  std::string title_;
  mutable std::mutex mu_;  // guards pending_, closing_, ended_by_
  std::optional<Pending> pending_;
  bool closing_ = false;
  std::string ended_by_ = "end of run";
  std::atomic<std::int64_t> offered_{0}, shown_{0};
  // frame rate: the steady-clock times of the last offers (render thread only)
  static constexpr int kRateWindow = 16;
  std::int64_t offer_ns_[kRateWindow] = {};
  std::thread gui_;
};

}  // namespace sd
