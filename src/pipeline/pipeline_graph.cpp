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
//     motion; one measured on a frame not rendered yet (analysis runs ahead) waits for that frame. Score and
//     ECC share one node so that relocalization never holds more than one of the arena's threads: as two
//     serial nodes on a 2-core machine they held both, and frames waited behind them. The node runs them in
//     a one-slot task_arena of its own: the candidate search's nested parallel_for otherwise spread over
//     both threads all the same (summary.json relocalization_threads: 2 without it, 1 with it).
// The calling thread waits in wait_for_all() while the capture thread runs, so that it works in the arena
// too (joining the capture thread first left a single worker thread for the whole graph).
// A frame's age starts when it was taken: in real time at its paced time stamp, so that decoding and any lag
// of the reader count (lossless: when its read began). Every costly stage checks the frame's age first
// (max_age_ms) and skips it when stale; drops are counted by reason.
// A stage that throws marks its frame failed and the run failed: the capture thread reads no more, frames
// in flight skip their stages and leave through render (writing their line, returning their credit), and
// the run ends with "frame N: <stage> failed: <what>". No exception leaves a node or the capture thread: one
// that did left a lossless run waiting for a credit for good, and a real-time one in std::terminate.
// The gate is an exact credit count kept here rather than a limiter_node, so that the capture thread can wait
// for a credit (lossless) on a condition variable, with no race between a refused put and the decrement that
// would have let it in; render returns the credit when a frame leaves the graph.
#include <tbb/flow_graph.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>

#include "core/latest_slot.h"
#include "core/progress.h"
#include "core/trace.h"
#include "pipeline/display_sink.h"
#include "pipeline/pipeline.h"
#include "pipeline/replay_pacer.h"
#include "pipeline/run_sinks.h"

namespace sd {

namespace {

struct Counters {
  std::int64_t in = 0, out = 0, relocalized = 0, propagated = 0, tracked = 0, predicted = 0, none = 0,
               failed = 0;
};

void account(Counters& c, const FrameJob& job) {
  ++c.out;
  switch (job.source) {
    case AlignmentSource::kRelocalized:
      ++c.relocalized;
      break;
    case AlignmentSource::kPropagated:
      ++c.propagated;
      break;
    case AlignmentSource::kTracked:
      ++c.tracked;
      break;
    case AlignmentSource::kPredicted:
      ++c.predicted;
      break;
    case AlignmentSource::kNone:
      ++c.none;
      break;
  }
}

void finishLatency(Pipeline& p, FrameJob& job) {
  const double e2e = nsToMs(steadyNowNs() - job.frame->t_capture_ns);
  job.latency_ms["end_to_end"] = e2e;
  p.stats().record("end_to_end", e2e);
}

// The first failure of a run (the frame, the stage, what it threw): the run ends with it. Failures of frames
// still in flight after it are not kept.
class RunFailure {
 public:
  /// Records a failure; false when one was recorded already.
  bool set(std::uint64_t frame, Stage stage, const std::string& what) {
    std::lock_guard<std::mutex> lock(mu_);
    if (failed_.load(std::memory_order_relaxed)) return false;
    frame_ = frame;
    stage_ = stage;
    what_ = what;
    failed_.store(true, std::memory_order_release);
    return true;
  }
  bool failed() const { return failed_.load(std::memory_order_acquire); }
  /// "frame N: <stage> failed: <what>"; empty when nothing failed.
  std::string message() const {
    std::lock_guard<std::mutex> lock(mu_);
    if (!failed_.load(std::memory_order_relaxed)) return {};
    return "frame " + std::to_string(frame_) + ": " + toString(stage_) + " failed: " + what_;
  }
  /// Copies the failure into `job` when it is the failed frame's (true).
  bool describe(FrameJob& job) const {
    std::lock_guard<std::mutex> lock(mu_);
    if (!failed_.load(std::memory_order_relaxed) || frame_ != job.frame->seq) return false;
    job.failed_stage = stage_;
    job.failure = what_;
    return true;
  }

 private:
  mutable std::mutex mu_;
  std::atomic<bool> failed_{false};
  std::uint64_t frame_ = 0;
  Stage stage_ = Stage::kCapture;
  std::string what_;
};

// Runs one stage of a job unless the job or the run failed already. An exception marks the job failed (its
// stage and message), records the run's failure and calls on_failure; nothing is thrown on, so that every
// job still reaches render and returns its credit (a lost credit stalls a lossless run for good).
template <class F, class OnFailure>
bool guarded(Pipeline& p, RunFailure& fail, FrameJob& job, Stage stage, OnFailure&& on_failure, F&& f) {
  if (job.failed_stage || fail.failed()) return false;
  std::string what;
  try {
    p.injectFault(stage, job.frame->seq);
    f();
    return true;
  } catch (const std::exception& e) {
    what = e.what();
  } catch (...) {
    what = "unknown exception";
  }
  job.failed_stage = stage;
  job.failure = what;
  if (fail.set(job.frame->seq, stage, what)) on_failure();
  return false;
}

// Reads the next frame. `read_start` is when the read (and decoding) began: a frame's latency counts its
// decoding. Testing: a slower decoder (inject_read_delay_ms), a source that throws on a frame
// (inject_fault_stage=capture).
std::shared_ptr<Frame> readFrame(Pipeline& p, FrameSource& src, std::string& error, Nanos& read_start) {
  read_start = steadyNowNs();
  FrameRead r = src.read();
  if (r.status != FrameStatus::kFrame) {
    if (r.status == FrameStatus::kError) error = r.error;
    return nullptr;
  }
  if (p.options().inject_read_delay_ms > 0)
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(p.options().inject_read_delay_ms));
  p.injectFault(Stage::kCapture, r.frame->seq);
  return std::make_shared<Frame>(*r.frame);
}

void runSequential(Pipeline& p, FrameSource& src, RunSinks& sinks, const RunOptions& opt, Counters& c,
                   std::string& error) {
  ProgressBar progress("replay", opt.progress);
  const long long total = src.frameCount().value_or(0);
  RunFailure fail;
  auto none = [] {};
  while (!(opt.stop && opt.stop->load())) {
    Nanos read_start = 0;
    std::shared_ptr<Frame> f;
    try {
      f = readFrame(p, src, error, read_start);
    } catch (const std::exception& e) {
      fail.set(static_cast<std::uint64_t>(c.in), Stage::kCapture, e.what());
      break;
    }
    if (!f) break;
    f->t_capture_ns = read_start;
    auto job = std::make_shared<FrameJob>();
    job->frame = f;
    job->order = static_cast<std::uint64_t>(c.in++);
    guarded(p, fail, *job, Stage::kPose, none, [&] { p.stepPose(*job); });
    guarded(p, fail, *job, Stage::kAnalyze, none, [&] { p.stepAnalyze(*job); });
    bool scored = false;
    if (p.wantsRelocalization(*job))
      guarded(p, fail, *job, Stage::kScore, none, [&] { scored = p.stepScore(*job); });
    if (scored) guarded(p, fail, *job, Stage::kEcc, none, [&] { p.stepRefine(*job); });
    guarded(p, fail, *job, Stage::kRender, none, [&] { p.stepRender(*job, std::nullopt); });
    if (job->failed_stage) {
      sinks.writeFailed(*job);
      ++c.failed;
      break;
    }
    finishLatency(p, *job);
    sinks.writeFrame(*job);
    account(c, *job);
    progress.update(c.out, total, "frames");
  }
  progress.finish();
  if (fail.failed()) error = fail.message();
}

void runFlowGraph(Pipeline& p, FrameSource& src, RunSinks& sinks, const RunOptions& opt, Counters& c,
                  std::string& error) {
  using namespace tbb::flow;
  const bool realtime = opt.realtime;
  p.realtime = realtime;
  graph g;
  ProgressBar progress("replay", opt.progress);
  const long long total = src.frameCount().value_or(0);
  std::mutex credit_mu;
  std::condition_variable credit_cv;
  int in_flight = 0;
  const int max_in_flight = p.options().max_in_flight;
  LatestSlot<Alignment> newest;
  std::mutex out_mu;  // sinks and counters: written by render only, read at the end
  RunFailure fail;
  // A failure wakes the capture thread, which then reads no more; the frames in flight skip their stages
  // and leave through render (returning their credits), so wait_for_all() returns.
  auto on_failure = [&] {
    { std::lock_guard<std::mutex> lock(credit_mu); }
    credit_cv.notify_all();
  };
  // Relocalization holds one thread (see the header comment): the scorer's nested parallel_for runs in an
  // arena of its own with one slot, so it neither takes the frame path's thread nor lets the waiting
  // scorer pick up frame-path tasks.
  tbb::task_arena reloc_arena(1);

  function_node<JobPtr, JobPtr> pose(g, serial, [&](JobPtr j) {
    Trace::global().nameThread("pipeline worker");
    guarded(p, fail, *j, Stage::kPose, on_failure, [&] { p.stepPose(*j); });
    return j;
  });
  function_node<JobPtr, continue_msg> render(g, serial, [&](JobPtr j) {
    FrameJob& job = *j;
    bool stale = false;
    const bool rendered = guarded(p, fail, job, Stage::kRender, on_failure, [&] {
      stale = p.tooOld(job, Stage::kRender);
      p.stepRender(job, newest.get(), !stale);
      finishLatency(p, job);
    });
    {
      std::lock_guard<std::mutex> lock(out_mu);
      if (rendered && stale) {
        sinks.writeDropped(*job.frame, DropReason::kStaleAtRender);
      } else if (rendered) {
        sinks.writeFrame(job);
        account(c, job);
      } else if (job.failed_stage || fail.describe(job)) {  // this frame failed (here or beside the path)
        sinks.writeFailed(job);
        ++c.failed;
      } else {  // in flight when another frame failed
        p.drop(DropReason::kRunFailed);
        sinks.writeDropped(*job.frame, DropReason::kRunFailed);
      }
      progress.update(c.out, total, "frames");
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
    reloc_arena.execute([&] {
      bool scored = false;
      guarded(p, fail, *j, Stage::kScore, on_failure, [&] { scored = p.stepScore(*j); });
      if (scored) guarded(p, fail, *j, Stage::kEcc, on_failure, [&] { p.stepRefine(*j); });
    });
    if (j->alignment && !j->failed_stage) newest.put(*j->alignment);
    return continue_msg();
  });
  // Lossless relocalization, on the frame path, restored to frame order before rendering.
  function_node<JobPtr, JobPtr> relocalize(
      g, static_cast<std::size_t>(p.options().lossless_reloc_concurrency), [&](JobPtr j) {
        bool scored = false;
        if (p.wantsRelocalization(*j))
          guarded(p, fail, *j, Stage::kScore, on_failure, [&] { scored = p.stepScore(*j); });
        if (scored) guarded(p, fail, *j, Stage::kEcc, on_failure, [&] { p.stepRefine(*j); });
        return j;
      });
  sequencer_node<JobPtr> order(g, [](const JobPtr& j) { return static_cast<std::size_t>(j->order); });

  function_node<JobPtr, JobPtr> analyze(g, serial, [&](JobPtr j) {
    const bool analyzed = guarded(p, fail, *j, Stage::kAnalyze, on_failure, [&] { p.stepAnalyze(*j); });
    if (realtime && analyzed && j->pose.ok() && p.wantsRealtimeRelocalization(*j)) {
      // A private copy for the relocalization branch: render and score never share a job.
      auto r = std::make_shared<FrameJob>();
      r->frame = j->frame;
      r->order = j->order;
      r->pose = j->pose;
      if (score.try_put(r)) {
        p.offered(*j);
      } else {
        p.drop(DropReason::kScorerBusy);
      }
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

  auto stopped = [&] { return opt.stop && opt.stop->load(); };
  g.reserve_wait();  // the capture thread is outside the graph: keep wait_for_all() waiting for it
  std::thread capture([&] {
    Trace::global().nameThread("capture");
    ReplayPacer pacer;  // real time: frames handed over as a camera delivers them
    std::uint64_t admitted = 0;
    try {
      while (!stopped() && !fail.failed()) {
        Nanos read_start = 0;
        std::shared_ptr<Frame> f = readFrame(p, src, error, read_start);
        if (!f) break;
        if (realtime) {
          const ReplayPacer::Times t = pacer.schedule(read_start, f->t_media_ns, steadyNowNs());
          std::this_thread::sleep_until(
              std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t.due)));
          f->t_capture_ns = t.taken;
        } else {
          f->t_capture_ns = read_start;  // lossless: from the start of its read, credit wait included
        }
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
            p.drop(DropReason::kGateFull);
            std::lock_guard<std::mutex> lock(out_mu);
            sinks.writeDropped(*f, DropReason::kGateFull);
            continue;
          }
        } else {
          TraceScope t("wait for credit", "queue");
          std::unique_lock<std::mutex> lock(credit_mu);
          // A returned credit and a failure notify; SIGINT cannot (a signal handler must not touch a
          // condition variable), so the stop flag is looked at every 50 ms while waiting.
          while (!credit_cv.wait_for(lock, std::chrono::milliseconds(50), [&] {
            return in_flight < max_in_flight || fail.failed() || stopped();
          })) {
          }
          if (in_flight >= max_in_flight) {  // stopped or failed while waiting: the frame was read, not run
            lock.unlock();
            --c.in;
            break;
          }
          depth = ++in_flight;
        }
        job->order = admitted++;
        Trace::global().counter("frames in flight", {{"frames", depth}});
        pose.try_put(job);
      }
    } catch (const std::exception& e) {  // the source (or the pacing) threw: the run ends with it
      fail.set(static_cast<std::uint64_t>(c.in), Stage::kCapture, e.what());
    } catch (...) {
      fail.set(static_cast<std::uint64_t>(c.in), Stage::kCapture, "unknown exception");
    }
    g.release_wait();
  });
  try {
    g.wait_for_all();
  } catch (const std::exception& e) {  // not from a stage (those are caught where they run)
    fail.set(0, Stage::kCapture, std::string("flow graph: ") + e.what());
    on_failure();
    g.wait_for_all();
  }
  capture.join();
  progress.finish();
  if (fail.failed()) error = fail.message();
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
  // overlay.mp4 at the source's rate (a 15 fps drive was written at 25 fps, so it played 1.7x fast).
  RunSinks sinks(opt.out_dir, source.frameRate().value_or(0.0), p.options().write_masks);
  sinks.setDisplay(opt.display);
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
  s.tracked = c.tracked;
  s.predicted = c.predicted;
  s.no_overlay = c.none;
  s.end_reason = !error.empty() ? error : (opt.stop && opt.stop->load()) ? "stopped" : "end of stream";
  s.json = p.stats().json();
  s.json["frames_in"] = c.in;
  s.json["frames_out"] = c.out;
  s.json["relocalized"] = c.relocalized;
  s.json["propagated"] = c.propagated;
  s.json["tracked"] = c.tracked;
  s.json["predicted"] = c.predicted;
  s.json["no_overlay"] = c.none;
  s.json["frames_failed"] = c.failed;
  s.json["relocalization_threads"] = p.relocalizationThreads();
  s.json["mode"] = opt.use_graph ? (opt.realtime ? "realtime" : "lossless") : "sequential";
  s.json["end_reason"] = s.end_reason;
  s.json["wall_s"] = wall_s;
  s.json["throughput_fps"] = wall_s > 0 ? c.out / wall_s : 0.0;
  s.json["cache"] = prefetchJson(p.prefetcher());
  if (!sinks.error().empty()) s.json["output_error"] = sinks.error();
  if (opt.display) {
    opt.display->close();
    s.json["display"] = opt.display->json();
  }
  if (!opt.trace_file.empty()) {
    Trace::global().disable();
    Trace::global().write(opt.trace_file);
  }
  return s;
}

}  // namespace sd
