#include "core/trace.h"

#include <sys/syscall.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

namespace sd {

namespace {

// Microseconds with nanosecond digits, as Chrome's format wants; exact for integer nanoseconds, so a nested
// event never sticks out of its parent by a rounding.
std::string micros(Nanos ns) {
  char buf[40];
  const Nanos a = ns < 0 ? -ns : ns;
  std::snprintf(buf, sizeof buf, "%s%lld.%03lld", ns < 0 ? "-" : "", static_cast<long long>(a / 1000),
                static_cast<long long>(a % 1000));
  return buf;
}

std::string jsonString(std::string_view s) {
  return nlohmann::json(std::string(s)).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

Trace::Trace() : pid_(static_cast<int>(::getpid())) {}
Trace::~Trace() = default;

Trace& Trace::global() {
  static Trace t;
  return t;
}

int Trace::currentTid() {
  thread_local const int tid = static_cast<int>(::syscall(SYS_gettid));
  return tid;
}

void Trace::enable(std::size_t max_events) {
  std::lock_guard<std::mutex> lock(mu_);
  events_.clear();
  dropped_ = 0;
  max_events_ = max_events;
  origin_ns_ = steadyNowNs();
  enabled_.store(true, std::memory_order_relaxed);
}

void Trace::disable() { enabled_.store(false, std::memory_order_relaxed); }

void Trace::nameThread(const std::string& name) {
  const int tid = currentTid();
  std::lock_guard<std::mutex> lock(mu_);
  if (thread_names_.emplace(tid, name).second) {
    thread_order_.push_back(tid);
  } else {
    thread_names_[tid] = name;
  }
}

void Trace::push(Event&& e) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!enabled_.load(std::memory_order_relaxed)) return;
  if (events_.size() >= max_events_) {
    ++dropped_;
    return;
  }
  e.ts_ns -= origin_ns_;
  // The viewers want an object of arguments (and of numbers for a counter).
  if (!e.args.is_null() && !e.args.is_object()) e.args = nlohmann::json{{"value", std::move(e.args)}};
  events_.push_back(std::move(e));
}

void Trace::complete(std::string_view name, std::string_view cat, Nanos begin_ns, Nanos end_ns,
                     nlohmann::json args) {
  if (!enabled()) return;
  push({'X', std::string(name), std::string(cat), begin_ns, std::max<Nanos>(0, end_ns - begin_ns),
        currentTid(), std::move(args)});
}

void Trace::counter(std::string_view name, const nlohmann::json& series, Nanos t_ns) {
  if (!enabled()) return;
  push({'C', std::string(name), "counter", t_ns, 0, currentTid(), series});
}

void Trace::instant(std::string_view name, std::string_view cat, nlohmann::json args, Nanos t_ns) {
  if (!enabled()) return;
  push({'i', std::string(name), std::string(cat), t_ns, 0, currentTid(), std::move(args)});
}

std::size_t Trace::eventCount() const {
  std::lock_guard<std::mutex> lock(mu_);
  return events_.size();
}

std::size_t Trace::droppedCount() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

void Trace::clear() {
  std::lock_guard<std::mutex> lock(mu_);
  events_.clear();
  dropped_ = 0;
}

void Trace::dumpTo(std::ostream& os) const {
  std::lock_guard<std::mutex> lock(mu_);
  const std::string pid = std::to_string(pid_);
  std::string out = "{\"traceEvents\":[\n";
  bool first = true;
  auto sep = [&] {
    if (out.size() > (1u << 16)) {  // stream in pieces: a long run's trace need not be in memory twice
      os << out;
      out.clear();
    }
    if (!first) out += ",\n";
    first = false;
  };
  sep();
  out += "{\"ph\":\"M\",\"name\":\"process_name\",\"pid\":" + pid +
         ",\"tid\":0,\"args\":{\"name\":\"safedrive\"}}";
  int order = 0;
  for (int tid : thread_order_) {
    const std::string t = std::to_string(tid);
    sep();
    out += "{\"ph\":\"M\",\"name\":\"thread_name\",\"pid\":" + pid + ",\"tid\":" + t +
           ",\"args\":{\"name\":" + jsonString(thread_names_.at(tid)) + "}}";
    sep();
    out += "{\"ph\":\"M\",\"name\":\"thread_sort_index\",\"pid\":" + pid + ",\"tid\":" + t +
           ",\"args\":{\"sort_index\":" + std::to_string(order++) + "}}";
  }
  for (const Event& e : events_) {
    sep();
    out += "{\"ph\":\"";
    out += e.ph;
    out +=
        "\",\"name\":" + jsonString(e.name) + ",\"cat\":" + jsonString(e.cat) + ",\"ts\":" + micros(e.ts_ns);
    if (e.ph == 'X') out += ",\"dur\":" + micros(e.dur_ns);
    if (e.ph == 'i') out += ",\"s\":\"t\"";
    out += ",\"pid\":" + pid + ",\"tid\":" + std::to_string(e.tid);
    if (!e.args.is_null())
      out += ",\"args\":" + e.args.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    out += "}";
  }
  out +=
      "\n],\"displayTimeUnit\":\"ms\",\"otherData\":{\"dropped_events\":" + std::to_string(dropped_) + "}}\n";
  os << out;
}

std::string Trace::dump() const {
  std::ostringstream os;
  dumpTo(os);
  return os.str();
}

void Trace::write(const std::string& path) const {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error(path + ": cannot open trace file for writing");
  dumpTo(out);
  if (!out.flush()) throw std::runtime_error(path + ": writing the trace failed");
}

}  // namespace sd
