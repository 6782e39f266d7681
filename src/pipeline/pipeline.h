#pragma once
// The real-time pipeline: capture -> pose interpolation (+ prefetch ahead) -> live analysis (motion, live
// lanes) -> candidate scoring -> ECC refinement -> overlay rendering.
//
// Pipeline holds the stage objects and one step function per stage (plain calls, no threads). Two drivers
// run the same steps: runSequential() in order, frame by frame (deterministic tests), and runGraph() on a
// oneTBB flow graph (pipeline_graph.cpp, the one file where the graph is wired), lossless or real-time.
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/frame.h"
#include "core/latency_stats.h"
#include "io/frame_source.h"
#include "pipeline/cached_views.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "stages/alignment_state.h"
#include "stages/alignment_tracker.h"
#include "stages/motion_tracker.h"
#include "stages/pose_interpolator.h"
#include "stages/visibility_gate.h"

namespace sd {

/// The pipeline's stages, as named in drop reasons, ages, errors and the fault-injection option.
enum class Stage { kCapture, kPose, kAnalyze, kScore, kEcc, kRender };
const char* toString(Stage s);
/// The stage of a name ("capture", "pose", ...); nullopt for any other.
std::optional<Stage> stageFromName(std::string_view name);

/// Where a frame's drawn alignment comes from (frames.jsonl "source").
enum class AlignmentSource {
  kRelocalized,  ///< measured on this frame
  kPropagated,   ///< measured on an earlier frame, carried by the tracked motion (tracking off)
  kTracked,  ///< tracking on: an earlier alignment carried by motion, then measured on this frame by tracking
  kPredicted,  ///< tracking on: carried by motion, tracking failed on this frame (confidence decays)
  kNone,       ///< none drawn
};
const char* toString(AlignmentSource s);

/// Why a frame or a relocalization was dropped (summary.json "drops", frames.jsonl "drop_reason"); the
/// pose lookup's own codes ("no_pose_<code>") are counted beside these.
enum class DropReason {
  kGateFull,       ///< real time: all credits taken when the frame arrived
  kScorerBusy,     ///< real time: the relocalizer was busy with an earlier frame
  kStaleAtScore,   ///< older than max_age_ms before scoring
  kStaleAtEcc,     ///< older than max_age_ms before ECC
  kStaleAtRender,  ///< older than max_age_ms before rendering
  kNoMatch,        ///< the candidate search found database views, none matching the frame
  kNoImagery,      ///< the candidate search found no database view at all near the frame's pose
  kRunFailed,      ///< in flight when another frame's stage failed: the run ended without it
};
constexpr int kDropReasons = 8;
const char* toString(DropReason r);

/// The newest alignment of database imagery to a live frame.
struct Alignment {
  std::uint64_t seq = 0;                          ///< the live frame it was computed on
  cv::Matx33d H = cv::Matx33d::eye();             ///< database pixels -> pixels of frame `seq`
  PreparedViewPtr db;                             ///< the database view
  std::shared_ptr<const LaneDetection> db_lanes;  ///< lanes on the database view
  int inliers = 0;
  double ecc_correlation = 0;  ///< 0 when ECC did not refine
  bool ecc_refined = false;
  double confidence = 0;    ///< in [0, 1], for the visibility gate
  RelativePoseResult pose;  ///< metric pose of frame `seq` against the view (ok = false when none)
  /// From the poses alone (no database view matched): drawn only once the live lanes confirm it.
  bool from_prior = false;
  bool prior_confirmed =
      false;  ///< from the poses, and confirmed by the live lanes of a frame it was drawn on
  /// From the poses corrected by the GPS error measured on earlier frames (gps_offset), with the corrected
  /// position's standard deviation across the road then (metres).
  bool from_corrected_pose = false;
  double offset_sigma_m = 0;
  /// The search's view was replaced by the one just behind the live camera (relative_pose.reanchor_back_m).
  bool reanchored = false;
  /// The last frame the alignment was measured on (relocalized on `seq`, or tracked since).
  std::uint64_t measured_seq = 0;
  /// Real time: the age of frame `seq` when scoring and ECC started on it (empty in lossless runs).
  std::map<std::string, double> age_at_start_ms;
};

/// One frame's work as it moves through the stages. Each stage writes only its own fields.
struct FrameJob {
  FramePtr frame;
  std::uint64_t order = 0;  ///< gap-free counter of frames admitted past the gate
  // pose stage
  PoseLookup pose;
  // analysis stage
  MotionResult motion;
  LaneDetection live_lanes;
  Features live_features;   ///< extracted only when the frame is relocalized
  MatchResult score_match;  ///< the chosen candidate's feature match (inlier points for ECC)
  // relocalization stages
  bool relocalize = false;             ///< chosen for relocalization
  std::string reloc_skip;              ///< why it was not (or why relocalization failed)
  std::optional<Alignment> alignment;  ///< this frame's own alignment, when relocalized successfully
  // render stage (outputs)
  AlignmentSource source = AlignmentSource::kNone;
  std::string source_reason;      ///< why "none" (or how old the propagated alignment is)
  std::optional<Alignment> used;  ///< the alignment drawn, carried to this frame
  /// The carried alignment from the poses, fitted to this frame's live lanes, when it was kept over this
  /// frame's own (prior.keep_carried_margin).
  std::optional<LaneFusionResult> carried_prior_fusion;
  ProjectedLanes lanes;  ///< lanes drawn, in this frame's pixels
  VisibilityResult visibility;
  double confidence = 0;       ///< tracking on: the temporal state's confidence in the drawn alignment
  double opacity = 1;          ///< tracking on: overlay opacity (fades as the confidence decays)
  bool tracked = false;        ///< tracking ran on this frame
  TrackResult track;           ///< its result
  std::string reloc_decision;  ///< tracking on: why a relocalization result was accepted or refused
  LaneFusionResult fusion;     ///< the projection checked against (and fitted to) the live lanes
  /// gps_offset on: the live pose the drawn alignment implies (measured_pose.ok: it measured the GPS error)
  std::optional<LivePoseFromH> measured_pose;
  /// the correction of the GPS pose after this frame: across the road, of the heading, its uncertainty
  double gps_lateral_m = 0, gps_heading_deg = 0, gps_sigma_m = 0;
  cv::Mat overlay;
  std::map<std::string, double> latency_ms;       ///< per stage, plus "end_to_end"
  std::map<std::string, double> age_at_start_ms;  ///< real time: frame age when each costly stage started
  // failure (the run ends with it)
  std::optional<Stage> failed_stage;  ///< the stage that threw on this frame
  std::string failure;                ///< what it threw
};
using JobPtr = std::shared_ptr<FrameJob>;

/// Where a run's outputs go: frames.jsonl, overlay.mp4, masks/, summary.json.
class RunSinks;
/// `--display`: the rendered frames in a window (app/display_sink.h).
class DisplaySink;

class Pipeline {
 public:
  /// Builds every stage; throws with the option or file at fault.
  Pipeline(const SafeDriveConfig& cfg, PoseInterpolator poses, std::shared_ptr<const ViewSource> views,
           const ViewRequest& shape);
  ~Pipeline();

  /// Live use (`safedrive run`): a GPS fix (or IMU sample) as it arrives, on the frames' media clock.
  /// Thread-safe against stepPose. Returns what is wrong (empty when accepted): times must increase.
  std::string addPose(const PoseSample& s);
  std::string addImu(const ImuSample& s);

  // The steps, one per stage. Each is a plain call; the drivers decide threads and order.
  void stepPose(FrameJob& job);     ///< pose at the frame's time; asks the prefetcher ahead
  void stepAnalyze(FrameJob& job);  ///< motion from the previous frame, live lanes (serial)
  bool stepScore(FrameJob& job);    ///< candidate search; false: nothing to refine
  void stepRefine(FrameJob& job);   ///< ECC and the database lanes -> job.alignment
  /// Serial, in frame order. `newest` is an alignment finished meanwhile on an earlier frame (real-time);
  /// draw=false only carries the motion state forward (a frame dropped as stale at render).
  void stepRender(FrameJob& job, const std::optional<Alignment>& newest, bool draw = true);
  /// Real time only: true (and counted as a drop) when the frame is older than max_age_ms; otherwise the
  /// stage goes ahead and its start age is kept in job.age_at_start_ms and the statistics
  /// ("start_age_<stage>"). Lossless runs record no ages: there frames wait for credits by design, and the
  /// outputs stay the same from run to run.
  bool tooOld(FrameJob& job, Stage stage);
  bool tooOld(FrameJob& job, const char* stage);  ///< by name (stageFromName)

  /// Counts a drop (no string built or compared: the reasons are registered once).
  void drop(DropReason r) { stats_.drop(drop_keys_[static_cast<int>(r)]); }
  /// Testing (pipeline.inject_fault_stage/_frame): throws std::runtime_error once. Lossless: on frame
  /// inject_fault_frame itself when it reaches the stage told to fail. Real time: on the first frame at or
  /// after it that does (frame N itself may be dropped before it, or the relocalizer busy). The drivers
  /// call it where each stage starts.
  void injectFault(Stage stage, std::uint64_t seq) const;

  /// Lossless policy: should this frame be relocalized? (deterministic: by order and pose).
  bool wantsRelocalization(const FrameJob& job) const;
  /// Real-time policy, called by the serial analysis stage for a frame with a pose: offer it to the
  /// relocalizer? Always without tracking (or track.reloc_every_frames = 1); with it, when tracking is not
  /// holding, when the view nearest the pose changed, and every reloc_every_frames-th frame. offered() tells
  /// it the relocalizer took the frame.
  bool wantsRealtimeRelocalization(const FrameJob& job);
  void offered(const FrameJob& job);

  LatencyStats& stats() { return stats_; }
  /// The most threads relocalization could use (the concurrency of the arena it ran in; 0: none ran).
  int relocalizationThreads() const { return reloc_threads_.load(); }
  ViewPrefetcher& prefetcher() { return *prefetcher_; }
  const SafeDriveConfig& config() const { return cfg_; }
  const PipelineOptions& options() const { return cfg_.pipeline; }
  bool realtime = false;  ///< set by the driver: enables age checks

 private:
  /// When no database view matched: the alignment of the nearest view from the poses alone (false: none).
  bool priorAlignment(FrameJob& job);
  /// The alignment from the poses at `pose` (the frame's own, or corrected by gps_offset), or none (why).
  std::optional<Alignment> priorAt(const FrameJob& job, const GeoPose& pose, std::string* why) const;
  /// gps_offset: a prior alignment of this frame from its pose corrected by the GPS error measured so far.
  void correctPrior(FrameJob& job, double t_s);
  /// gps_offset: the drawn alignment, measured on this frame, as a measurement of the GPS error.
  void measureGpsOffset(FrameJob& job, double t_s);
  SafeDriveConfig cfg_;
  Relocalizer reloc_;
  PoseInterpolator poses_;
  mutable std::mutex poses_mu_;  ///< guards poses_ while live fixes are added (addPose) during a run
  std::shared_ptr<const ViewSource> views_;
  ViewRequest shape_;
  std::unique_ptr<ViewPrefetcher> prefetcher_;
  std::unique_ptr<PreparedViewProvider> provider_;
  MotionTracker motion_;
  VisibilityGate gate_;
  LaneFusion fusion_;
  PriorAligner prior_;
  LaneFusion prior_fusion_;  ///< the fit of a prior alignment to the live lanes (wider scan)
  GpsOffset gps_offset_;     ///< the GPS error measured by drawn alignments (render stage only)
  LaneProjector projector_;
  OverlayRenderer overlay_;
  LatencyStats stats_;
  LatencyStats::Key drop_keys_[kDropReasons] = {};
  LatencyStats::Key latency_keys_[6] = {};    // by Stage: the stage's own time
  LatencyStats::Key start_age_keys_[6] = {};  // by Stage: "start_age_<stage>"
  std::optional<Stage> fault_stage_;          // pipeline.inject_fault_stage, parsed once
  mutable std::atomic<bool> fault_fired_{false};
  std::atomic<int> reloc_threads_{0};
  /// Tracking on: measures current_ on this frame (tracking), or lets its confidence decay; false when it
  /// is lost (current_ is then reset).
  bool trackCurrent(FrameJob& job, bool motion_lost);
  /// Tracking on: should the relocalized alignment `a` (carried to this frame) replace the tracked current_?
  bool acceptRelocalization(FrameJob& job, const Alignment& a);
  // prior.keep_carried_margin: true when the carried confirmed alignment from the poses is kept over `fresh`.
  bool keepCarriedPrior(FrameJob& job, const Alignment& fresh);
  AlignmentTracker tracker_;
  // relocalization schedule (real time; touched by the serial analysis stage only)
  std::uint64_t last_offered_order_ = 0;
  bool offered_any_ = false;
  std::string offered_view_key_;
  std::atomic<bool> tracking_holds_{false};  // written by render, read by analysis
  // render state (touched by stepRender only, which runs serially)
  AlignmentState state_;
  std::optional<Alignment> current_;              // carried to the last rendered frame
  std::map<std::uint64_t, cv::Matx33d> motions_;  // recent frame-to-frame motions by seq, for async results
  std::map<std::uint64_t, bool> motion_ok_;
};

struct RunOptions {
  bool realtime = false;   ///< pace by time stamps, drop frames that cannot be admitted, age checks on
  bool use_graph = true;   ///< false: the sequential runner (always lossless)
  std::string out_dir;     ///< outputs
  std::string trace_file;  ///< Chrome trace JSON, when not empty
  bool progress = true;    ///< progress bar on stderr
  std::atomic<bool>* stop = nullptr;  ///< set to end the run early (SIGINT): outputs are still flushed
  /// A window the rendered frames are also handed to (never waited for); closed at the end of the run, its
  /// counts in summary.json "display". Null: none.
  DisplaySink* display = nullptr;
};

struct RunSummary {
  std::int64_t frames_in = 0;   ///< frames read from the source
  std::int64_t frames_out = 0;  ///< frames rendered and written
  std::int64_t relocalized = 0, propagated = 0, no_overlay = 0;
  std::int64_t tracked = 0, predicted = 0;  ///< tracking on (propagated stays 0)
  std::string end_reason;                   ///< "end of stream", "stopped", or the source's error
  nlohmann::json json;                      ///< summary.json contents
};

/// Runs a whole stream through the pipeline and writes the outputs; returns the end-of-run summary.
RunSummary runPipeline(Pipeline& p, FrameSource& source, const RunOptions& opt);

}  // namespace sd
