// `--display` (app/display_sink.h): the window image as a pure function (the overlay unchanged above, the
// latency line under it); no display -> one line and a non-zero exit at setup, before any frame; and on a
// real X server (Xvfb, started here on a display it picks itself) a replay with the window ends normally
// with frames shown, and closing the window (WM_DELETE_WINDOW, as a window manager's close button sends it)
// or pressing q ends a real-time run as SIGINT does.
#include <doctest/doctest.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <xcb/xcb.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "pipeline/display_sink.h"
#include "test_support.h"

extern char** environ;

using namespace sd;
using namespace sd::test;

namespace {

/// Sets (or, with nullopt, removes) an environment variable for this scope; the children started in it
/// inherit it.
class EnvScope {
 public:
  EnvScope(std::string name, std::optional<std::string> value) : name_(std::move(name)) {
    if (const char* old = std::getenv(name_.c_str())) old_ = old;
    if (value) {
      ::setenv(name_.c_str(), value->c_str(), 1);
    } else {
      ::unsetenv(name_.c_str());
    }
  }
  ~EnvScope() {
    if (old_) {
      ::setenv(name_.c_str(), old_->c_str(), 1);
    } else {
      ::unsetenv(name_.c_str());
    }
  }

 private:
  std::string name_;
  std::optional<std::string> old_;
};

/// Xvfb on a display number it chooses (-displayfd: it writes the number once it accepts connections).
class Xvfb {
 public:
  explicit Xvfb(const fs::path& log) {
    int fds[2];
    REQUIRE(::pipe(fds) == 0);
    const std::string fd = std::to_string(fds[1]);
    std::vector<std::string> args = {"Xvfb", "-displayfd", fd,          "-screen",
                                     "0",    "800x600x24", "-nolisten", "tcp"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addclose(&fa, fds[0]);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    const int rc = posix_spawnp(&pid_, "Xvfb", &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    ::close(fds[1]);
    if (rc != 0) {
      ::close(fds[0]);
      FAIL("cannot start Xvfb (" << std::strerror(rc) << "): tools/bootstrap.sh installs it (package xvfb)");
    }
    // The number, then a newline; the timeout only bounds a server that never comes up.
    std::string number;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (number.find('\n') == std::string::npos && std::chrono::steady_clock::now() < deadline) {
      pollfd p{fds[0], POLLIN, 0};
      if (::poll(&p, 1, 1000) <= 0) continue;
      char buf[16];
      const ssize_t n = ::read(fds[0], buf, sizeof buf);
      if (n <= 0) break;  // Xvfb exited
      number.append(buf, static_cast<size_t>(n));
    }
    ::close(fds[0]);
    REQUIRE_MESSAGE(number.find('\n') != std::string::npos, "Xvfb gave no display number; its log: " << log);
    display_ = ":" + number.substr(0, number.find('\n'));
    // ready: its socket is there
    REQUIRE(fs::exists("/tmp/.X11-unix/X" + display_.substr(1)));
  }
  ~Xvfb() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  const std::string& display() const { return display_; }

 private:
  pid_t pid_ = -1;
  std::string display_;
};

/// A client of the X server, to find the window by its title and act on it as a user would.
class XClient {
 public:
  explicit XClient(const std::string& display) {
    c_ = xcb_connect(display.c_str(), nullptr);
    REQUIRE(xcb_connection_has_error(c_) == 0);
    root_ = xcb_setup_roots_iterator(xcb_get_setup(c_)).data->root;
    // windows created and mapped under the root are reported: waiting for one needs no polling loop
    const std::uint32_t mask = XCB_EVENT_MASK_SUBSTRUCTURE_NOTIFY;
    xcb_change_window_attributes(c_, root_, XCB_CW_EVENT_MASK, &mask);
    xcb_flush(c_);
  }
  ~XClient() { xcb_disconnect(c_); }

  /// The mapped top-level window titled `title`, waiting up to timeout_s for it to appear.
  xcb_window_t waitForWindow(const std::string& title, double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    for (;;) {
      if (xcb_window_t w = find(title)) return w;
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return 0;
      pollfd p{xcb_get_file_descriptor(c_), POLLIN, 0};
      ::poll(&p, 1, static_cast<int>(left.count()));
      while (xcb_generic_event_t* e = xcb_poll_for_event(c_)) std::free(e);
    }
  }
  /// What a window manager's close button sends.
  void close(xcb_window_t w) {
    xcb_client_message_event_t ev{};
    ev.response_type = XCB_CLIENT_MESSAGE;
    ev.format = 32;
    ev.window = w;
    ev.type = atom("WM_PROTOCOLS");
    ev.data.data32[0] = atom("WM_DELETE_WINDOW");
    ev.data.data32[1] = XCB_CURRENT_TIME;
    xcb_send_event(c_, 0, w, XCB_EVENT_MASK_NO_EVENT, reinterpret_cast<const char*>(&ev));
    xcb_flush(c_);
  }
  /// A key press and release of the key that types `ch` (ASCII), sent to the window.
  void type(xcb_window_t w, char ch) {
    const xcb_keycode_t code = keycodeOf(static_cast<std::uint32_t>(ch));
    REQUIRE(code != 0);
    for (const std::uint8_t kind : {XCB_KEY_PRESS, XCB_KEY_RELEASE}) {
      xcb_key_press_event_t ev{};
      ev.response_type = kind;
      ev.detail = code;
      ev.time = XCB_CURRENT_TIME;
      ev.root = root_;
      ev.event = w;
      ev.same_screen = 1;
      xcb_send_event(c_, 0, w, kind == XCB_KEY_PRESS ? XCB_EVENT_MASK_KEY_PRESS : XCB_EVENT_MASK_KEY_RELEASE,
                     reinterpret_cast<const char*>(&ev));
    }
    xcb_flush(c_);
  }

 private:
  xcb_atom_t atom(const char* name) {
    xcb_intern_atom_reply_t* r = xcb_intern_atom_reply(
        c_, xcb_intern_atom(c_, 0, static_cast<std::uint16_t>(std::strlen(name)), name), nullptr);
    REQUIRE(r != nullptr);
    const xcb_atom_t a = r->atom;
    std::free(r);
    return a;
  }
  xcb_window_t find(const std::string& title) {
    xcb_query_tree_reply_t* tree = xcb_query_tree_reply(c_, xcb_query_tree(c_, root_), nullptr);
    if (!tree) return 0;
    xcb_window_t found = 0;
    const xcb_window_t* kids = xcb_query_tree_children(tree);
    for (int i = 0; i < xcb_query_tree_children_length(tree) && !found; ++i) {
      xcb_get_window_attributes_reply_t* attr =
          xcb_get_window_attributes_reply(c_, xcb_get_window_attributes(c_, kids[i]), nullptr);
      const bool mapped = attr && attr->map_state == XCB_MAP_STATE_VIEWABLE;
      std::free(attr);
      if (!mapped) continue;
      xcb_get_property_reply_t* p = xcb_get_property_reply(
          c_, xcb_get_property(c_, 0, kids[i], XCB_ATOM_WM_NAME, XCB_GET_PROPERTY_TYPE_ANY, 0, 256), nullptr);
      if (p && std::string(static_cast<const char*>(xcb_get_property_value(p)),
                           static_cast<size_t>(xcb_get_property_value_length(p))) == title)
        found = kids[i];
      std::free(p);
    }
    std::free(tree);
    return found;
  }
  xcb_keycode_t keycodeOf(std::uint32_t keysym) {
    const xcb_setup_t* setup = xcb_get_setup(c_);
    const int first = setup->min_keycode, count = setup->max_keycode - setup->min_keycode + 1;
    xcb_get_keyboard_mapping_reply_t* m = xcb_get_keyboard_mapping_reply(
        c_, xcb_get_keyboard_mapping(c_, static_cast<xcb_keycode_t>(first), static_cast<std::uint8_t>(count)),
        nullptr);
    if (!m) return 0;
    const xcb_keysym_t* syms = xcb_get_keyboard_mapping_keysyms(m);
    xcb_keycode_t code = 0;
    for (int k = 0; k < count && !code; ++k)
      for (int j = 0; j < m->keysyms_per_keycode; ++j)
        if (syms[k * m->keysyms_per_keycode + j] == keysym) code = static_cast<xcb_keycode_t>(first + k);
    std::free(m);
    return code;
  }

  xcb_connection_t* c_ = nullptr;
  xcb_window_t root_ = 0;
};

cv::Mat testOverlay() {
  cv::Mat m(240, 320, CV_8UC3);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) m.at<cv::Vec3b>(y, x) = cv::Vec3b(x % 256, y % 256, (x + y) % 200 + 30);
  return m;
}

}  // namespace

TEST_CASE("display: the latency line says the frame, its end-to-end time, the frame rate and the source") {
  CHECK(displayLine({12, 41.66, 14.93, "tracked"}) ==
        "frame 12 | 41.7 ms end to end | 14.9 fps | overlay: tracked");
  CHECK(displayLine({0, 250.0, 0, "none"}) == "frame 0 | 250.0 ms end to end | -- fps | overlay: none");
}

TEST_CASE("display: the window image is the overlay unchanged above a band with the latency line in it") {
  const cv::Mat overlay = testOverlay();
  const DisplayInfo info{7, 123.4, 29.8, "relocalized"};
  const cv::Mat img = composeDisplayImage(overlay, info);
  REQUIRE(img.type() == CV_8UC3);
  REQUIRE(img.cols == overlay.cols);
  REQUIRE(img.rows > overlay.rows + 8);
  // the frame's pixels are the overlay's, every one
  CHECK(cv::norm(img.rowRange(0, overlay.rows), overlay, cv::NORM_INF) == 0);
  // the band: black but for the text, which is white, inside the width (not cut off), and says the info
  cv::Mat band;
  cv::cvtColor(img.rowRange(overlay.rows, img.rows), band, cv::COLOR_BGR2GRAY);
  std::vector<cv::Point> ink;
  cv::findNonZero(band, ink);
  REQUIRE(ink.size() > 100);
  double lo = 0, hi = 0;
  cv::minMaxLoc(band, &lo, &hi);
  CHECK(hi > 200);  // white (anti-aliased: the thin strokes' centres may miss a full pixel)
  const cv::Rect box = cv::boundingRect(ink);
  CHECK(box.x >= 4);
  CHECK(box.x + box.width <= band.cols - 4);
  CHECK(box.y >= 1);
  CHECK(box.y + box.height <= band.rows - 1);
  CHECK(box.width > band.cols / 2);  // the whole line, scaled to the width
  // another frame's line draws other text over the same overlay, in a window of the same size
  const cv::Mat other = composeDisplayImage(overlay, DisplayInfo{8, 80.0, 29.8, "tracked"});
  REQUIRE(other.size() == img.size());
  CHECK(cv::norm(other.rowRange(0, overlay.rows), overlay, cv::NORM_INF) == 0);
  CHECK(cv::norm(other.rowRange(overlay.rows, other.rows), img.rowRange(overlay.rows, img.rows),
                 cv::NORM_INF) > 0);
  // a wide frame: the text is larger, still inside
  cv::Mat wide;
  cv::resize(overlay, wide, cv::Size(1280, 960));
  const cv::Mat big = composeDisplayImage(wide, info);
  CHECK(big.rows - wide.rows > img.rows - overlay.rows);
  CHECK(cv::norm(big.rowRange(0, wide.rows), wide, cv::NORM_INF) == 0);
  // only BGR8 frames are shown
  CHECK_THROWS(composeDisplayImage(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), info));
}

TEST_CASE("display: without a display, --display exits non-zero at setup with one line saying why") {
  const fs::path dir = tempDir("display-none");
  const Drive d = makeWornDrive("display-none", 4);
  const EnvScope no_wayland("WAYLAND_DISPLAY", std::nullopt);
  {
    const EnvScope no_display("DISPLAY", std::nullopt);
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(dir / "replay", {"--display"})));
    INFO(r.output);
    CHECK(r.exit_code != 0);
    CHECK(r.output ==
          "safedrive: --display: no display to open a window on (neither DISPLAY nor "
          "WAYLAND_DISPLAY is set)\n");
    CHECK(!fs::exists(dir / "replay" / "frames.jsonl"));  // no frame was read
    const RunResult l = runSafedrive("run --camera " + (d.dir / "live" / "video.mp4").string() + " --db " +
                                     (d.dir / "db").string() + " --out " + (dir / "run").string() +
                                     " --display --no-progress");
    INFO(l.output);
    CHECK(l.exit_code != 0);
    CHECK(l.output.find("--display: no display to open a window on") != std::string::npos);
    CHECK(std::count(l.output.begin(), l.output.end(), '\n') == 1);
    CHECK(!fs::exists(dir / "run" / "frames.jsonl"));
  }
  {
    // a display no X server serves (Qt itself would abort the process there)
    int n = 150;
    while (fs::exists("/tmp/.X11-unix/X" + std::to_string(n))) ++n;
    const EnvScope dead("DISPLAY", ":" + std::to_string(n));
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(dir / "replay-dead", {"--display"})));
    INFO(r.output);
    CHECK(r.exit_code != 0);
    CHECK(r.output == "safedrive: --display: cannot connect to the X server of DISPLAY=:" +
                          std::to_string(n) + " (no X server there, or access refused)\n");
    CHECK(!fs::exists(dir / "replay-dead" / "frames.jsonl"));
  }
  fs::remove_all(dir);
  fs::remove_all(d.dir.parent_path());
}

TEST_CASE("display: on an X server (Xvfb) a replay shows its frames and ends normally") {
  const fs::path dir = tempDir("display-xvfb");
  const Xvfb x(dir / "xvfb.log");
  const EnvScope display("DISPLAY", x.display());
  const Drive d = makeWornDrive("display-xvfb", 20);
  const RunResult r = runSafedrive(shellJoin(d.replayArgs(dir / "out", {"--display"})));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const json s = readJson(dir / "out" / "summary.json");
  CHECK(s["end_reason"] == "end of stream");
  REQUIRE(s.contains("display"));
  const json& w = s["display"];
  CHECK(w["ended_by"] == "end of run");
  CHECK(w["frames_offered"].get<int>() == s["frames_out"].get<int>());
  CHECK(w["frames_offered"].get<int>() == d.frames);
  // the frame waiting at the end is shown before the window closes: at least one, whatever the timing
  CHECK(w["frames_shown"].get<int>() >= 1);
  CHECK(w["frames_shown"].get<int>() <= w["frames_offered"].get<int>());
  CHECK(w["frames_dropped"].get<int>() == w["frames_offered"].get<int>() - w["frames_shown"].get<int>());
  CHECK(r.output.find("display: {") != std::string::npos);
  fs::remove_all(dir);
  fs::remove_all(d.dir.parent_path());
}

TEST_CASE("display: closing the window, or q in it, ends a real-time run as SIGINT does") {
  const fs::path dir = tempDir("display-close");
  const Xvfb x(dir / "xvfb.log");
  const EnvScope display("DISPLAY", x.display());
  const Drive d = makeWornDrive("display-close", 60);  // 4 s of frames at 15 frames/s
  for (const std::string how : {"window closed", "q pressed"}) {
    CAPTURE(how);
    const fs::path out = dir / (how == "q pressed" ? "q" : "close");
    Child child(d.replayArgs(out, {"--realtime", "--display"}), out.string() + ".log");
    const bool started = child.waitForLines(out / "frames.jsonl", 5, 300);
    INFO(child.output());
    REQUIRE(started);
    XClient client(x.display());
    const xcb_window_t w = client.waitForWindow("SafeDrive", 60);
    REQUIRE(w != 0);
    if (how == "q pressed") {
      client.type(w, 'q');
    } else {
      client.close(w);
    }
    const int code = child.wait();
    const std::string log = child.output();
    INFO(log);
    CHECK(code == 0);
    CHECK(log.find("display: " + how + ": stopping the run") != std::string::npos);
    CHECK(log.find("frames in ") != std::string::npos);
    const json s = readJson(out / "summary.json");
    CHECK(s["end_reason"] == "stopped");
    CHECK(s["frames_in"].get<int>() < d.frames);  // stopped early, not at the end of the file
    CHECK(s["display"]["ended_by"] == how);
    CHECK(readJsonl(out / "frames.jsonl").size() == s["frames_in"].get<size_t>());  // every line flushed
  }
  fs::remove_all(dir);
  fs::remove_all(d.dir.parent_path());
}
