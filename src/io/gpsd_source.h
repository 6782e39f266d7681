#pragma once
// Live fixes from a running gpsd, over its TCP JSON protocol (https://gpsd.io/gpsd_json.html).
//
// Why a plain socket and not libgps: gpsd's wire protocol is stable JSON lines, and the TPV parser the gpsd
// JSON log reader uses (io/poses/gpsd_json.h, gpsdTpvToSample) is then the one parser of both, so a recorded
// stream (GpsdEvent::json) replays through `replay --poses` exactly as it arrived. libgps 3.22's gps_read()
// and gps_waiting() have changed signatures between releases (3.19, 3.20) and give no way to wait on a stop
// request together with the socket, which the reconnect loop here needs (poll on the socket and a wake pipe).
//
// A background thread connects to host:port, sends `?WATCH={"enable":true,"json":true};` and turns every TPV
// report into an event: kFix (a PoseSample: t_s = the TPV's UTC time in Unix seconds, lat, lon, altitude,
// track -> heading, speed, accuracy = RMS of epx/epy, else eph), kNoFix (a TPV with mode 0/1 or without a
// position or time: a no-fix period, marked as such and counted), kConnected / kDisconnected. When gpsd goes
// away (killed, restarted, the socket closes or errs) the thread reconnects with a backoff that doubles from
// reconnect_min_s to reconnect_max_s, for as long as the source lives. Every event carries the steady-clock
// time it was received, which maps the UTC fix times onto the pipeline's clock (GpsdClockMap).
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/time.h"
#include "io/pose_log.h"

namespace sd {

struct GpsdSourceOptions {
  std::string host = "127.0.0.1";   ///< gpsd's address (name or numeric)
  int port = 2947;                  ///< gpsd's TCP port
  double connect_timeout_s = 2.0;   ///< one connection attempt gives up after this long
  double reconnect_min_s = 0.1;     ///< first wait after a failed attempt or a lost connection
  double reconnect_max_s = 2.0;     ///< the wait doubles up to this
  double silence_timeout_s = 5.0;   ///< connected but no report for this long: the connection is dropped and
                                    ///< made anew (a gpsd that hangs, a half-open TCP connection)
  std::size_t max_queued = 100000;  ///< events kept for the consumer; the oldest are dropped past this

  /// Empty when usable, else what is wrong (naming the option).
  std::string check() const;
};

/// "gpsd://HOST:PORT", "gpsd://HOST" (port 2947) or "HOST:PORT" to options. Throws std::invalid_argument
/// naming the text.
GpsdSourceOptions parseGpsdUrl(const std::string& url);

enum class GpsdEventKind {
  kConnected,     ///< the connection is up (detail: gpsd's release from its VERSION report, when seen)
  kDisconnected,  ///< the connection was lost (detail: why); a reconnect follows
  kFix,           ///< `sample` holds a fix
  kNoFix,         ///< gpsd reported an epoch without a fix (mode 0/1, or no position or time)
};

struct GpsdEvent {
  GpsdEventKind kind = GpsdEventKind::kFix;
  PoseSample sample;        ///< kFix: the fix (t_s = UTC Unix seconds)
  int mode = 0;             ///< kFix / kNoFix: the TPV mode (0 unknown, 1 no fix, 2 2D, 3 3D)
  bool same_epoch = false;  ///< kFix: the same time as the previous fix (gpsd reports an epoch again as more
                            ///< sentences arrive); the newer values refine it
  Nanos t_received_ns = 0;  ///< steady clock, when the line was read
  std::string json;         ///< kFix / kNoFix: the TPV line as received (a gpsd JSON log line)
  std::string detail;       ///< kConnected / kDisconnected: what happened
};

struct GpsdStatus {
  bool connected = false;
  std::int64_t connects = 0;         ///< successful connections (1 + reconnects)
  std::int64_t failed_attempts = 0;  ///< connection attempts that failed
  std::int64_t fixes = 0;            ///< kFix events
  std::int64_t no_fix = 0;           ///< kNoFix events
  std::int64_t no_fix_periods = 0;   ///< runs of kNoFix events (a fix, or the start, before each)
  bool in_no_fix = false;            ///< the newest TPV had no fix
  std::int64_t bad_lines = 0;        ///< lines that are not JSON or a TPV with a field of the wrong type
  std::int64_t dropped_events = 0;   ///< events dropped because the consumer fell behind (max_queued)
  std::string last_error;            ///< the newest connection error or bad line, for messages
};

class GpsdSource {
 public:
  /// Starts the connection thread; does not wait for gpsd (it may come up later). Throws
  /// std::invalid_argument when the options are unusable.
  explicit GpsdSource(GpsdSourceOptions options);
  ~GpsdSource();  ///< stops the thread and closes the connection
  GpsdSource(const GpsdSource&) = delete;
  GpsdSource& operator=(const GpsdSource&) = delete;

  /// The next event, waiting up to timeout_s for one; nullopt when none came in time or after stop().
  std::optional<GpsdEvent> next(double timeout_s);
  /// Every event queued now, without waiting.
  std::vector<GpsdEvent> drain();
  GpsdStatus status() const;
  const GpsdSourceOptions& options() const { return opt_; }
  std::string describe() const;  ///< "gpsd 127.0.0.1:2947"
  /// Ends the thread (idempotent); next() then returns what is queued, then nullopt.
  void stop();

 private:
  void run();
  /// One connection: returns when it is lost or stop() is called; `why` says how it ended.
  void session(int fd, std::string& why);
  void push(GpsdEvent e);
  void handleLine(const std::string& line);
  bool waitStop(double seconds);  ///< waits for stop() up to `seconds`; true when stopping

  GpsdSourceOptions opt_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<GpsdEvent> queue_;
  GpsdStatus status_;
  std::optional<double> last_fix_t_;
  bool stopping_ = false;
  int wake_[2] = {-1, -1};  ///< self-pipe: stop() wakes the poll of the connection thread
  std::thread thread_;
};

/// Maps UTC fix times onto the steady clock: offset = the smallest (receive steady time - fix UTC time)
/// seen, i.e. the fix time plus the shortest delivery delay. Fixes are then placed at their own time on the
/// frames' clock, not at when they happened to arrive.
class GpsdClockMap {
 public:
  void observe(double fix_utc_s, Nanos received_steady_ns);
  bool ready() const { return offset_ns_.has_value(); }
  /// steady-clock nanoseconds of a fix time; requires ready().
  Nanos toSteadyNs(double fix_utc_s) const;

 private:
  std::optional<Nanos> offset_ns_;
};

}  // namespace sd
