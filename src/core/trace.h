#pragma once
// Chrome trace-event JSON (opens in Perfetto and chrome://tracing): complete events ("ph":"X", ts/dur in
// microseconds) per stage and thread, thread_name metadata so that each thread is its own track, counter
// events
// ("ph":"C") for queue depths and instant events ("ph":"i") for drops.
//
// Thread-safe. Cheap when disabled: a TraceScope then costs one relaxed atomic load, no clock read, no
// allocation. Events are kept in memory (up to a cap; the rest are counted as dropped) and written at the end
// of a run, so a killed run loses its trace (not its frames.jsonl).
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "core/time.h"

namespace sd {

class Trace {
 public:
  Trace();
  ~Trace();
  Trace(const Trace&) = delete;
  Trace& operator=(const Trace&) = delete;

  /// The process-wide trace that TraceScope records into unless given another.
  static Trace& global();

  /// Starts recording (clearing earlier events); time 0 of the trace is now. At most max_events are kept.
  void enable(std::size_t max_events = 2'000'000);
  /// Stops recording; the events so far stay until clear() or the next enable().
  void disable();
  bool enabled() const { return enabled_.load(std::memory_order_relaxed); }

  /// Names the calling thread's track. Kept while disabled too, so threads can be named at start-up.
  void nameThread(const std::string& name);
  /// The OS thread id of the calling thread, as written to "tid".
  static int currentTid();

  /// A complete event [begin_ns, end_ns] on the steady clock, on the calling thread's track.
  void complete(std::string_view name, std::string_view cat, Nanos begin_ns, Nanos end_ns,
                nlohmann::json args = nullptr);
  /// A counter sample: track `name`, one series per key of `series` (e.g. {"score": 3, "ecc": 1}).
  void counter(std::string_view name, const nlohmann::json& series, Nanos t_ns = steadyNowNs());
  /// An instant event (a drop, a failure) on the calling thread's track.
  void instant(std::string_view name, std::string_view cat, nlohmann::json args = nullptr,
               Nanos t_ns = steadyNowNs());

  std::size_t eventCount() const;
  std::size_t droppedCount() const;

  /// The whole trace as JSON text: {"traceEvents":[...],"displayTimeUnit":"ms","otherData":{...}}.
  std::string dump() const;
  /// Writes dump() to a file; throws std::runtime_error naming the file.
  void write(const std::string& path) const;
  void clear();

 private:
  struct Event {
    char ph;
    std::string name;
    std::string cat;
    Nanos ts_ns;   // relative to origin_ns_
    Nanos dur_ns;  // X only
    int tid;
    nlohmann::json args;
  };
  void push(Event&& e);
  void dumpTo(std::ostream& os) const;

  std::atomic<bool> enabled_{false};
  mutable std::mutex mu_;
  Nanos origin_ns_ = 0;
  std::size_t max_events_ = 0;
  std::size_t dropped_ = 0;
  std::vector<Event> events_;
  std::map<int, std::string> thread_names_;  // tid -> name
  std::vector<int> thread_order_;            // tids in naming order (track order in the viewer)
  int pid_ = 0;
};

/// Records a complete event from construction to destruction on the calling thread's track.
/// `name` and `cat` must outlive the scope (string literals).
class TraceScope {
 public:
  explicit TraceScope(const char* name, const char* cat = "stage", Trace& trace = Trace::global())
      : trace_(trace), name_(name), cat_(cat), active_(trace.enabled()) {
    if (active_) begin_ns_ = steadyNowNs();
  }
  ~TraceScope() {
    if (active_ && trace_.enabled()) trace_.complete(name_, cat_, begin_ns_, steadyNowNs(), std::move(args_));
  }
  TraceScope(const TraceScope&) = delete;
  TraceScope& operator=(const TraceScope&) = delete;

  /// Adds an argument shown with the event; nothing happens when the trace is disabled.
  template <class T>
  TraceScope& arg(const char* key, T&& value) {
    if (active_) args_[key] = std::forward<T>(value);
    return *this;
  }
  bool active() const { return active_; }

 private:
  Trace& trace_;
  const char* name_;
  const char* cat_;
  bool active_;
  Nanos begin_ns_ = 0;
  nlohmann::json args_;
};

}  // namespace sd
