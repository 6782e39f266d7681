// The one file where the pipeline is wired: the sequential runner and the oneTBB flow graph.
//
// Lossless graph (default replay; every frame processed, the same output every run):
//   capture thread -> gate (max_in_flight credits) -> pose (serial) -> analyze (serial)
//     -> relocalize (score + ECC, lossless_reloc_concurrency) -> order (sequencer_node) -> render (serial)
//     -> gate.decrementer
// Real-time graph (--realtime; latest frame wins, latency bounded):
//   capture thread (paced by the time stamps; a frame the gate refuses is dropped) -> gate -> pose -> analyze
//     -> render (serial) -> gate.decrementer
//   analyze also offers the frame to score + ECC (one serial, rejecting node: a busy relocalizer skips the
//     frame) -> the newest alignment (LatestSlot), which render picks up and carries forward by the tracked
//     motion. Score and ECC share one node so that relocalization never holds more than one of the arena's
//     threads: as two serial nodes on a 2-core machine they held both, and frames waited behind them.
// The calling thread waits in wait_for_all() while the capture thread runs, so that it works in the arena
// too (joining the capture thread first left a single worker thread for the whole graph).
// Every costly stage checks the frame's age first (max_age_ms) and skips it when stale; drops are counted
// by reason. The gate is an exact credit count kept here rather than a limiter_node, so that the capture
// thread can wait for a credit (lossless) on a condition variable, with no race between a refused put and
// the decrement that would have let it in; render returns the credit when a frame leaves the graph.
#include <tbb/flow_graph.h>

#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>

#include "app/pipeline.h"
#include "app/run_sinks.h"
#include "core/latest_slot.h"
#include "core/trace.h"

namespace sd {

namespace {

class Progress {
 public:
  Progress(bool on, std::optional<std::int64_t> total) : on_(on), total_(total.value_or(0)) {}
  void tick(std::int64_t done) {
    if (!on_) return;
    const Nanos now = steadyNowNs();
    if (now - last_ < 200'000'000 && (total_ == 0 || done < total_)) return;
    last_ = now;
    if (total_ > 0) {
      const int width = 40, filled = static_cast<int>(width * done / std::max<std::int64_t>(1, total_));
      std::fprintf(stderr, "\r[%.*s%*s] %lld/%lld frames", filled, "########################################",
                   width - filled, "", static_cast<long long>(done), static_cast<long long>(total_));
    } else {
      std::fprintf(stderr, "\r%lld frames", static_cast<long long>(done));
    }
    std::fflush(stderr);
  }
  void done() {
    if (on_) std::fprintf(stderr, "\n");
  }

 private:
  bool on_;
  std::int64_t total_;
  Nanos last_ = 0;
};

struct Counters {
  std::int64_t in = 0, out = 0, relocalized = 0, propagated = 0, none = 0;
};

void account(Counters& c, const FrameJob& job) {
  ++c.out;
  if (job.source == "relocalized")
    ++c.relocalized;
  else if (job.source == "propagated")
    ++c.propagated;
  else
    ++c.none;
}

void finishLatency(Pipeline& p, FrameJob& job) {
  const double e2e = nsToMs(steadyNowNs() - job.frame->t_capture_ns);
  job.latency_ms["end_to_end"] = e2e;
  p.stats().record("end_to_end", e2e);
}

// Reads the next frame, restamping its capture time now (the moment it enters the system).
FramePtr readFrame(FrameSource& src, std::string& error, bool& ended) {
  FrameRead r = src.read();
  if (r.status == FrameStatus::kFrame) {
    auto f = std::make_shared<Frame>(*r.frame);
    f->t_capture_ns = steadyNowNs();
    return f;
  }
  ended = true;
  if (r.status == FrameStatus::kError) error = r.error;
  return nullptr;
}

void runSequential(Pipeline& p, FrameSource& src, RunSinks& sinks, const RunOptions& opt, Counters& c,
                   std::string& error) {
  Progress progress(opt.progress, src.frameCount());
  bool ended = false;
  while (!(opt.stop && opt.stop->load())) {
    FramePtr f = readFrame(src, error, ended);
    if (!f) break;
    auto job = std::make_shared<FrameJob>();
    job->frame = f;
    job->order = static_cast<std::uint64_t>(c.in++);
    p.stepPose(*job);
    p.stepAnalyze(*job);
    if (p.wantsRelocalization(*job) && p.stepScore(*job)) p.stepRefine(*job);
    p.stepRender(*job, std::nullopt);
    finishLatency(p, *job);
    sinks.writeFrame(*job);
    account(c, *job);
    progress.tick(c.out);
  }
  progress.done();
}

void runFlowGraph(Pipeline& p, FrameSource& src, RunSinks& sinks, const RunOptions& opt, Counters& c,
                  std::string& error) {
  using namespace tbb::flow;
  const bool realtime = opt.realtime;
  p.realtime = realtime;
  graph g;
  Progress progress(opt.progress, src.frameCount());
  std::mutex credit_mu;
  std::condition_variable credit_cv;
  int in_flight = 0;
  const int max_in_flight = p.options().max_in_flight;
  LatestSlot<Alignment> newest;
  std::mutex out_mu;  // sinks and counters: written by render only, read at the end

  function_node<JobPtr, JobPtr> pose(g, serial, [&](JobPtr j) {
    Trace::global().nameThread("pipeline worker");
    p.stepPose(*j);
    return j;
  });
  function_node<JobPtr, continue_msg> render(g, serial, [&](JobPtr j) {
    const bool stale = p.tooOld(*j, "render");
    p.stepRender(*j, newest.get(), !stale);
    finishLatency(p, *j);
    {
      std::lock_guard<std::mutex> lock(out_mu);
      if (stale) {
        sinks.writeDropped(*j->frame, "stale_at_render");
      } else {
        sinks.writeFrame(*j);
        account(c, *j);
      }
      progress.tick(c.out);
    }
    {
      std::lock_guard<std::mutex> lock(credit_mu);
      --in_flight;
      Trace::global().counter("frames in flight", {{"frames", in_flight}});
    }
    credit_cv.notify_one();
    return continue_msg();
  });

  // Real-time relocalization, off the frame path: score and ECC in one serial node, so that relocalization
  // holds at most one of the arena's threads (two on this machine) and the frame path always has another.
  function_node<JobPtr, continue_msg, rejecting> score(g, serial, [&](JobPtr j) {
    if (p.stepScore(*j)) p.stepRefine(*j);
    if (j->alignment) newest.put(*j->alignment);
    return continue_msg();
  });
  // Lossless relocalization, on the frame path, restored to frame order before rendering.
  function_node<JobPtr, JobPtr> relocalize(
      g, static_cast<std::size_t>(p.options().lossless_reloc_concurrency), [&](JobPtr j) {
        if (p.wantsRelocalization(*j) && p.stepScore(*j)) p.stepRefine(*j);
        return j;
      });
  sequencer_node<JobPtr> order(g, [](const JobPtr& j) { return static_cast<std::size_t>(j->order); });

  function_node<JobPtr, JobPtr> analyze(g, serial, [&](JobPtr j) {
    p.stepAnalyze(*j);
    if (realtime && j->pose.ok()) {
      // A private copy for the relocalization branch: render and score never share a job.
      auto r = std::make_shared<FrameJob>();
      r->frame = j->frame;
      r->order = j->order;
      r->pose = j->pose;
      if (!score.try_put(r)) p.stats().drop("scorer_busy");
    }
    return j;
  });

  make_edge(pose, analyze);
  if (realtime) {
    make_edge(analyze, render);
  } else {
    make_edge(analyze, relocalize);
    make_edge(relocalize, order);
    make_edge(order, render);
  }

  g.reserve_wait();  // the capture thread is outside the graph: keep wait_for_all() waiting for it
  std::thread capture([&] {
    Trace::global().nameThread("capture");
    Nanos t0_wall = 0, t0_media = 0;
    std::uint64_t admitted = 0;
    while (!(opt.stop && opt.stop->load())) {
      FrameRead r = src.read();
      if (r.status != FrameStatus::kFrame) {
        if (r.status == FrameStatus::kError) error = r.error;
        break;
      }
      if (realtime) {  // a live camera delivers frames at their own pace
        if (c.in == 0) {
          t0_wall = steadyNowNs();
          t0_media = r.frame->t_media_ns;
        } else {
          std::this_thread::sleep_until(std::chrono::steady_clock::time_point(
              std::chrono::nanoseconds(t0_wall + (r.frame->t_media_ns - t0_media))));
        }
      }
      auto f = std::make_shared<Frame>(*r.frame);
      f->t_capture_ns = steadyNowNs();
      ++c.in;
      auto job = std::make_shared<FrameJob>();
      job->frame = f;
      int depth = 0;
      if (realtime) {
        bool admit = false;
        {
          std::lock_guard<std::mutex> lock(credit_mu);
          admit = in_flight < max_in_flight;
          if (admit) depth = ++in_flight;
        }
        if (!admit) {
          p.stats().drop("gate_full");
          std::lock_guard<std::mutex> lock(out_mu);
          sinks.writeDropped(*f, "gate_full");
          continue;
        }
      } else {
        TraceScope t("wait for credit", "queue");
        std::unique_lock<std::mutex> lock(credit_mu);
        credit_cv.wait(lock, [&] { return in_flight < max_in_flight; });
        depth = ++in_flight;
      }
      job->order = admitted++;
      Trace::global().counter("frames in flight", {{"frames", depth}});
      pose.try_put(job);
    }
    g.release_wait();
  });
  g.wait_for_all();
  capture.join();
  progress.done();
}

nlohmann::json prefetchJson(const ViewPrefetcher& pf) {
  const PrefetchCounters c = pf.counters();
  const CacheCounters k = pf.cacheCounters();
  return {{"requested", c.requested}, {"fetched", c.fetched},
          {"hits", c.hits},           {"misses", c.misses},
          {"late", c.late},           {"failed_gets", c.failed_gets},
          {"evictions", k.evictions}, {"entries", k.entries},
          {"bytes", k.bytes},         {"budget_bytes", k.budget_bytes},
          {"failures", c.failures},   {"cancelled", c.cancelled}};
}

}  // namespace

RunSummary runPipeline(Pipeline& p, FrameSource& source, const RunOptions& opt) {
  if (!opt.trace_file.empty()) Trace::global().enable();
  RunSinks sinks(opt.out_dir, 0.0, p.options().write_masks);
  Counters c;
  std::string error;
  const Nanos t0 = steadyNowNs();
  if (opt.use_graph) {
    runFlowGraph(p, source, sinks, opt, c, error);
  } else {
    runSequential(p, source, sinks, opt, c, error);
  }
  const double wall_s = nsToS(steadyNowNs() - t0);
  sinks.close();
  RunSummary s;
  s.frames_in = c.in;
  s.frames_out = c.out;
  s.relocalized = c.relocalized;
  s.propagated = c.propagated;
  s.no_overlay = c.none;
  s.end_reason = !error.empty() ? error : (opt.stop && opt.stop->load()) ? "stopped" : "end of stream";
  s.json = p.stats().json();
  s.json["frames_in"] = c.in;
  s.json["frames_out"] = c.out;
  s.json["relocalized"] = c.relocalized;
  s.json["propagated"] = c.propagated;
  s.json["no_overlay"] = c.none;
  s.json["mode"] = opt.use_graph ? (opt.realtime ? "realtime" : "lossless") : "sequential";
  s.json["end_reason"] = s.end_reason;
  s.json["wall_s"] = wall_s;
  s.json["throughput_fps"] = wall_s > 0 ? c.out / wall_s : 0.0;
  s.json["cache"] = prefetchJson(p.prefetcher());
  if (!sinks.error().empty()) s.json["output_error"] = sinks.error();
  if (!opt.trace_file.empty()) {
    Trace::global().disable();
    Trace::global().write(opt.trace_file);
  }
  return s;
}

}  // namespace sd
