#include "pipeline/pipeline.h"

#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include "core/camera.h"
#include "core/homography.h"
#include "core/image_util.h"
#include "core/trace.h"

namespace sd {

const char* toString(Stage s) {
  switch (s) {
    case Stage::kCapture:
      return "capture";
    case Stage::kPose:
      return "pose";
    case Stage::kAnalyze:
      return "analyze";
    case Stage::kScore:
      return "score";
    case Stage::kEcc:
      return "ecc";
    case Stage::kRender:
      return "render";
  }
  return "?";
}

std::optional<Stage> stageFromName(std::string_view name) {
  for (Stage s : {Stage::kCapture, Stage::kPose, Stage::kAnalyze, Stage::kScore, Stage::kEcc, Stage::kRender})
    if (name == toString(s)) return s;
  return std::nullopt;
}

const char* toString(AlignmentSource s) {
  switch (s) {
    case AlignmentSource::kRelocalized:
      return "relocalized";
    case AlignmentSource::kPropagated:
      return "propagated";
    case AlignmentSource::kTracked:
      return "tracked";
    case AlignmentSource::kPredicted:
      return "predicted";
    case AlignmentSource::kNone:
      return "none";
  }
  return "?";
}

const char* toString(DropReason r) {
  switch (r) {
    case DropReason::kGateFull:
      return "gate_full";
    case DropReason::kScorerBusy:
      return "scorer_busy";
    case DropReason::kStaleAtScore:
      return "stale_at_score";
    case DropReason::kStaleAtEcc:
      return "stale_at_ecc";
    case DropReason::kStaleAtRender:
      return "stale_at_render";
    case DropReason::kNoMatch:
      return "no_match";
    case DropReason::kNoImagery:
      return "no_imagery";
    case DropReason::kRunFailed:
      return "run_failed";
  }
  return "?";
}

namespace {

/// The view of the given shape (size, fov) at a live pose: position, heading and pitch.
ViewRequest requestAt(ViewRequest shape, const GeoPose& pose) {
  shape.lat_deg = pose.lat_deg;
  shape.lon_deg = pose.lon_deg;
  shape.heading_deg = pose.heading_deg;
  shape.pitch_deg = pose.pitch_deg;
  return shape;
}

// The view provider as relocalization sees it, also noting the number of threads of the arena each call
// runs in: the candidate search calls it from inside its parallel_for, so the largest value seen is the
// number of threads relocalization could use.
class ThreadNotingProvider : public PreparedViewProvider {
 public:
  ThreadNotingProvider(std::unique_ptr<PreparedViewProvider> inner, std::atomic<int>& max_threads)
      : inner_(std::move(inner)), max_threads_(max_threads) {}
  std::string key(const ViewRequest& req) const override { return inner_->key(req); }
  PreparedViewPtr get(const ViewRequest& req, std::string* why) const override {
    const int n = tbb::this_task_arena::max_concurrency();
    int seen = max_threads_.load(std::memory_order_relaxed);
    while (n > seen && !max_threads_.compare_exchange_weak(seen, n, std::memory_order_relaxed)) {
    }
    return inner_->get(req, why);
  }

 private:
  std::unique_ptr<PreparedViewProvider> inner_;
  std::atomic<int>& max_threads_;
};

}  // namespace

Pipeline::Pipeline(const SafeDriveConfig& cfg, PoseInterpolator poses,
                   std::shared_ptr<const ViewSource> views, const ViewRequest& shape)
    : cfg_(cfg),
      reloc_(cfg),
      poses_(std::move(poses)),
      views_(std::move(views)),
      shape_(shape),
      motion_(cfg.motion),
      gate_(cfg.visibility),
      fusion_(cfg.fusion),
      prior_(cfg.prior),
      prior_fusion_(cfg.prior.fitOptions(cfg.fusion)),
      gps_offset_(cfg.gps_offset),
      projector_(cfg.projector),
      overlay_(cfg.overlay),
      tracker_(cfg.track),
      state_(cfg.track_state) {
  if (auto err = cfg.pipeline.check(); !err.empty()) throw std::invalid_argument("pipeline: " + err);
  const FeatureMatcher& matcher = reloc_.matcher();
  const LaneDetector& lanes = reloc_.laneDetector();
  prefetcher_ = std::make_unique<ViewPrefetcher>(
      cfg.prefetch, *views_, [this](const GeoPose& g) { return reloc_.search().gridRequests(g, shape_); },
      [&matcher, &lanes, src = views_.get()](const ViewRequest&, View&& v) {
        return prepareView(std::move(v), matcher, lanes, src);  // src: derived data kept in a store
      });
  provider_ = std::make_unique<ThreadNotingProvider>(
      std::make_unique<CachedViewProvider>(*prefetcher_, *views_, matcher, lanes), reloc_threads_);
  for (int r = 0; r < kDropReasons; ++r) drop_keys_[r] = stats_.dropKey(toString(static_cast<DropReason>(r)));
  for (Stage st : {Stage::kPose, Stage::kAnalyze, Stage::kScore, Stage::kEcc, Stage::kRender}) {
    latency_keys_[static_cast<int>(st)] = stats_.stageKey(toString(st));
    start_age_keys_[static_cast<int>(st)] = stats_.stageKey(std::string("start_age_") + toString(st));
  }
  if (!cfg.pipeline.inject_fault_stage.empty()) fault_stage_ = stageFromName(cfg.pipeline.inject_fault_stage);
}

void Pipeline::injectFault(Stage stage, std::uint64_t seq) const {
  if (fault_stage_ != stage || cfg_.pipeline.inject_fault_frame < 0) return;
  const auto first = static_cast<std::uint64_t>(cfg_.pipeline.inject_fault_frame);
  // Lossless runs reach the named frame itself, but may relocalize two frames at once
  // (lossless_reloc_concurrency): "at or after" would let whichever gets there first throw.
  if (realtime ? seq < first : seq != first) return;
  if (fault_fired_.exchange(true)) return;
  throw std::runtime_error(std::string("injected fault (pipeline.inject_fault_stage=") + toString(stage) +
                           ")");
}

Pipeline::~Pipeline() = default;

bool Pipeline::tooOld(FrameJob& job, const char* stage) {
  const std::optional<Stage> s = stageFromName(stage);
  if (!s) throw std::logic_error(std::string("Pipeline::tooOld: no stage ") + stage);
  return tooOld(job, *s);
}

bool Pipeline::tooOld(FrameJob& job, Stage stage) {
  if (!realtime) return false;
  const double age_ms = nsToMs(steadyNowNs() - job.frame->t_capture_ns);
  if (age_ms > cfg_.pipeline.max_age_ms) {
    switch (stage) {
      case Stage::kScore:
        drop(DropReason::kStaleAtScore);
        break;
      case Stage::kEcc:
        drop(DropReason::kStaleAtEcc);
        break;
      case Stage::kRender:
        drop(DropReason::kStaleAtRender);
        break;
      default:
        stats_.drop(std::string("stale_at_") + toString(stage));  // no age check there today
    }
    return true;
  }
  job.age_at_start_ms[toString(stage)] = age_ms;
  stats_.record(start_age_keys_[static_cast<int>(stage)], age_ms);
  return false;
}

std::string Pipeline::addPose(const PoseSample& s) {
  std::lock_guard<std::mutex> lock(poses_mu_);
  return poses_.add(s);
}

std::string Pipeline::addImu(const ImuSample& s) {
  std::lock_guard<std::mutex> lock(poses_mu_);
  return poses_.addImu(s);
}

void Pipeline::stepPose(FrameJob& job) {
  TraceScope t("pose");
  Stopwatch sw;
  {
    std::lock_guard<std::mutex> lock(poses_mu_);
    job.pose = poses_.at(job.frame->t_media_ns);
  }
  if (job.pose.ok()) {
    prefetcher_->ahead(*job.pose.pose, job.pose.speed_mps);
  } else {
    stats_.drop("no_pose_" + job.pose.code);
  }
  job.latency_ms["pose"] = sw.ms();
  stats_.record(latency_keys_[static_cast<int>(Stage::kPose)], job.latency_ms["pose"]);
}

void Pipeline::stepAnalyze(FrameJob& job) {
  TraceScope t("analyze");
  Stopwatch sw;
  if (cfg_.pipeline.inject_analyze_delay_ms > 0)  // overload testing: a slower frame path, on purpose
    std::this_thread::sleep_for(
        std::chrono::duration<double, std::milli>(cfg_.pipeline.inject_analyze_delay_ms));
  job.motion = motion_.track(job.frame->image);
  job.live_lanes = reloc_.laneDetector().detect(job.frame->image);
  job.latency_ms["analyze"] = sw.ms();
  stats_.record(latency_keys_[static_cast<int>(Stage::kAnalyze)], job.latency_ms["analyze"]);
}

bool Pipeline::wantsRelocalization(const FrameJob& job) const {
  return job.pose.ok() && job.order % static_cast<std::uint64_t>(cfg_.pipeline.relocalize_every) == 0;
}

bool Pipeline::wantsRealtimeRelocalization(const FrameJob& job) {
  const AlignmentTrackerOptions& o = cfg_.track;
  if (!o.enabled || o.reloc_every_frames <= 1 || !offered_any_ || !job.pose.ok()) return true;
  if (!tracking_holds_.load(std::memory_order_acquire)) return true;
  if (job.order >= last_offered_order_ + static_cast<std::uint64_t>(o.reloc_every_frames)) return true;
  return provider_->key(requestAt(shape_, *job.pose.pose)) != offered_view_key_;
}

void Pipeline::offered(const FrameJob& job) {
  offered_any_ = true;
  last_offered_order_ = job.order;
  if (!job.pose.ok() || cfg_.track.reloc_every_frames <= 1) return;
  offered_view_key_ = provider_->key(requestAt(shape_, *job.pose.pose));
}

bool Pipeline::stepScore(FrameJob& job) {
  if (!job.pose.ok()) {
    job.reloc_skip = "no pose: " + job.pose.reason;
    return false;
  }
  if (tooOld(job, Stage::kScore)) {
    job.reloc_skip = "stale before scoring";
    return false;
  }
  TraceScope t("score");
  Stopwatch sw;
  if (cfg_.pipeline.inject_score_delay_ms > 0)  // overload testing: a slower scorer, on purpose
    std::this_thread::sleep_for(
        std::chrono::duration<double, std::milli>(cfg_.pipeline.inject_score_delay_ms));
  job.live_features = reloc_.matcher().extract(job.frame->image);
  SearchResult s = reloc_.search().search(job.live_features, *job.pose.pose, shape_, *provider_);
  job.latency_ms["score"] = sw.ms();
  stats_.record(latency_keys_[static_cast<int>(Stage::kScore)], job.latency_ms["score"]);
  if (!s.ok) {
    // No view at all near the pose (a road the store does not cover) is not a failed match: said so.
    const bool no_imagery = s.requests > 0 && s.views_scored == 0;
    job.reloc_skip = no_imagery ? "no imagery: " + s.reason : s.reason;
    drop(no_imagery ? DropReason::kNoImagery : DropReason::kNoMatch);
    return priorAlignment(job);
  }
  Alignment a;
  a.seq = job.frame->seq;
  a.measured_seq = a.seq;
  a.H = s.match.H;
  a.db = s.best;
  a.inliers = s.match.inliers;
  a.age_at_start_ms = job.age_at_start_ms;
  job.alignment = a;
  job.score_match = std::move(s.match);
  return true;
}

bool Pipeline::priorAlignment(FrameJob& job) {
  if (!prior_.options().enabled || !job.pose.ok()) return false;
  Stopwatch sw;
  std::string why;
  job.alignment = priorAt(job, *job.pose.pose, &why);
  job.latency_ms["prior"] = sw.ms();
  if (!why.empty()) job.reloc_skip += "; prior alignment: " + why;
  return false;  // nothing to refine: the live lanes confirm it or not, at rendering
}

std::optional<Alignment> Pipeline::priorAt(const FrameJob& job, const GeoPose& pose, std::string* why) const {
  const PreparedViewPtr db = provider_->get(requestAt(shape_, pose), why);
  if (!db) return std::nullopt;
  const cv::Size size = job.frame->image.size();
  const PriorAlignmentResult r =
      prior_.align(db->view, pose, CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height));
  if (!r.ok) {
    if (why) *why = r.reason;
    return std::nullopt;
  }
  Alignment a;
  a.seq = job.frame->seq;
  a.measured_seq = a.seq;
  a.H = r.H;
  a.db = db;
  a.db_lanes = lanesOf(*db, reloc_.laneDetector());
  a.from_prior = true;
  a.confidence = 0.5;
  a.age_at_start_ms = job.age_at_start_ms;
  return a;
}

void Pipeline::correctPrior(FrameJob& job, double t_s) {
  if (!gps_offset_.options().enabled || !prior_.options().enabled || !job.pose.ok() ||
      !gps_offset_.active(t_s))
    return;
  // Only where this frame's own alignment would come from the poses (no database view matched it), or where
  // its view matched by fewer inliers than prefer_reckoned_below_inliers while the reckoned pose is known
  // within draw_unconfirmed_below_m across the road.
  const GpsOffsetOptions& o = gps_offset_.options();
  const bool from_poses = job.alignment ? job.alignment->from_prior : job.relocalize;
  const bool weak_match =
      job.alignment && !job.alignment->from_prior && job.alignment->inliers < o.prefer_reckoned_below_inliers;
  if (!from_poses && !weak_match) return;
  const double sigma_m = gps_offset_.sigmaM(t_s, *job.pose.pose);
  if (weak_match && !(sigma_m < o.draw_unconfirmed_below_m)) return;
  Stopwatch sw;
  std::string why;
  std::optional<Alignment> a = priorAt(job, gps_offset_.corrected(t_s, *job.pose.pose), &why);
  job.latency_ms["gps_offset"] = sw.ms();
  if (!a) return;
  a->from_corrected_pose = true;
  a->offset_sigma_m = sigma_m;
  job.alignment = std::move(a);
}

void Pipeline::measureGpsOffset(FrameJob& job, double t_s) {
  const GpsOffsetOptions& o = gps_offset_.options();
  if (!o.enabled || !job.pose.ok() || !current_ || current_->seq != job.frame->seq) return;
  const FusionDecision d = job.fusion.decision;
  // Measured on this frame: a database view's match the live lanes do not contradict, or an alignment from
  // the poses they confirmed (an unconfirmed one drawn from the corrected pose is the estimate itself).
  const bool confirmed = d == FusionDecision::kConfirmed;
  if (d == FusionDecision::kRejected || (current_->from_prior && !confirmed)) return;
  const cv::Size size = job.frame->image.size();
  job.measured_pose = prior_.livePose(current_->db->view, job.fusion.H,
                                      CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height));
  LivePoseFromH& m = *job.measured_pose;
  if (m.ok && std::abs(m.height_m - prior_.options().live_camera_height_m) > o.max_height_error_m) {
    m.ok = false;
    m.reason = "implied camera height " + formatNumber(m.height_m) + " m";
  }
  if (m.ok)
    gps_offset_.measured(t_s, *job.pose.pose, m.pose, confirmed ? o.confirmed_sigma_m : o.unchecked_sigma_m);
}

void Pipeline::stepRefine(FrameJob& job) {
  if (!job.alignment) return;
  if (tooOld(job, "ecc")) {
    job.reloc_skip = "stale before ECC";
    job.alignment.reset();
    return;
  }
  TraceScope t("ecc");
  Stopwatch sw;
  Alignment& a = *job.alignment;
  a.age_at_start_ms = job.age_at_start_ms;
  // Lanes lie on the road: draw them with the road-plane homography, from the metric pose against the
  // database view and a neighbour when there is one, else refined from the ECC one.
  if (cfg_.relative_pose.enabled) {
    a.pose = reloc_.relativePose(*a.db, job.live_features, job.frame->image.size(), shape_.fov_deg,
                                 *provider_, &job.score_match);
    job.latency_ms["relative_pose"] = a.pose.time_ms;
    Stopwatch rw;
    if (reloc_.reanchor(a.db, job.score_match, a.pose, job.live_features, job.frame->image.size(),
                        shape_.fov_deg, *provider_)) {
      a.inliers = job.score_match.inliers;
      a.reanchored = true;
      job.latency_ms["reanchor"] = rw.ms();
    }
  }
  {
    Stopwatch aw;
    if (reloc_.alongRoad(a.db, job.score_match, a.pose, job.live_features, job.frame->image.size(), shape_,
                         *provider_)) {
      a.inliers = job.score_match.inliers;
      job.latency_ms["along"] = aw.ms();
    }
  }
  const EccResult e = reloc_.refine(a.db->view.image, job.frame->image, job.score_match);
  a.ecc_refined = e.refined;
  a.db_lanes = lanesOf(*a.db, reloc_.laneDetector());
  RoadPlaneResult road = reloc_.refineRoad(a.db->view, job.frame->image, e.H, shape_.fov_deg, &a.pose);
  const cv::Size size = job.frame->image.size();
  road = reloc_.checkRoadAgainstLive(std::move(road), e.H, *a.db_lanes, job.live_lanes,
                                     CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height),
                                     job.pose.ok() ? job.pose.pose->pitch_deg : 0.0,
                                     job.pose.ok() ? job.pose.pose->roll_deg : 0.0, nullptr, a.pose.ok);
  a.H = road.H;
  a.ecc_correlation = e.refined ? e.correlation : 0.0;
  a.confidence = e.refined ? std::clamp(e.correlation, 0.0, 1.0)
                           : (job.score_match.matches > 0
                                  ? static_cast<double>(job.score_match.inliers) / job.score_match.matches
                                  : 0.0);
  job.latency_ms["ecc"] = sw.ms();
  stats_.record("ecc", job.latency_ms["ecc"]);
}

void Pipeline::stepRender(FrameJob& job, const std::optional<Alignment>& newest, bool draw) {
  TraceScope t("render");
  Stopwatch sw;
  if (cfg_.pipeline.inject_render_delay_ms > 0)  // testing: a slow render, so that analysis runs ahead
    std::this_thread::sleep_for(
        std::chrono::duration<double, std::milli>(cfg_.pipeline.inject_render_delay_ms));
  const std::uint64_t seq = job.frame->seq;
  motions_[seq] = job.motion.H;
  motion_ok_[seq] = job.motion.ok;
  while (motions_.size() > 512) {
    motion_ok_.erase(motions_.begin()->first);
    motions_.erase(motions_.begin());
  }
  const bool tracking = cfg_.track.enabled;
  const double t_s = nsToS(job.frame->t_media_ns);
  // Carry the last drawn alignment to this frame. With tracking, an alignment whose motion was lost is
  // kept where it was, as the start of tracking (lost with it when tracking fails too).
  bool motion_lost = false;
  if (current_) {
    if (job.motion.ok) {
      current_->H = normalizeH(job.motion.H * current_->H);
    } else if (tracking && !current_->from_prior) {
      motion_lost = true;
    } else {
      current_.reset();
      state_.reset();
      job.source_reason = "motion lost: " + job.motion.reason;
    }
  }
  if (gps_offset_.options().visual_turn) {
    const cv::Size size = job.frame->image.size();
    const CameraIntrinsics K = CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height);
    // Measured where the frame-to-frame motion has scenery above the horizon to hold it (in fog the
    // corners are all on the near road, and the homography's motion at the horizon is extrapolated: noise).
    const bool held =
        job.motion.ok && job.motion.inliers_above_middle >= gps_offset_.options().visual_turn_min_points;
    gps_offset_.observeTurn(
        t_s, held ? yawRightDeg(job.motion.H, K.fx, K.cx, K.cy) : std::numeric_limits<double>::quiet_NaN());
  }
  if (job.pose.ok()) gps_offset_.observe(t_s, *job.pose.pose);
  correctPrior(job, t_s);
  // A newer alignment (this frame's own, or one finished since on an earlier frame) replaces it. One measured
  // on a later frame (analysis runs ahead of rendering in real time) is in that frame's pixels, and the
  // motion back to this one is not known: it waits until its own frame is rendered.
  std::optional<Alignment> fresh = job.alignment ? job.alignment : newest;
  if (fresh && fresh->seq > seq) fresh.reset();
  // A prior alignment (poses only) does not replace one measured from features.
  if (fresh && (!current_ || fresh->seq > current_->seq) &&
      (!fresh->from_prior || !current_ || current_->from_prior)) {
    Alignment a = *fresh;
    bool carried = true;
    for (auto it = motions_.upper_bound(a.seq); it != motions_.end() && it->first <= seq; ++it) {
      if (!motion_ok_[it->first]) {
        carried = false;
        break;
      }
      a.H = normalizeH(it->second * a.H);
    }
    if (carried && tracking && !acceptRelocalization(job, a)) carried = false;
    if (carried && keepCarriedPrior(job, a)) carried = false;
    if (carried) {
      current_ = a;
      motion_lost = false;
      if (tracking) state_.measured(t_s, 1.0);  // measured (on frame a.seq)
    }
  }
  if (current_ && current_->seq == seq) {
    job.source = AlignmentSource::kRelocalized;
  } else if (current_ && tracking) {
    trackCurrent(job, motion_lost);  // kTracked, kPredicted, or lost (current_ reset)
  } else if (current_) {
    job.source = AlignmentSource::kPropagated;
    job.source_reason = "alignment of frame " + std::to_string(current_->seq);
  }
  if (!current_) {
    job.source = AlignmentSource::kNone;
    if (job.source_reason.empty())
      job.source_reason = job.reloc_skip.empty() ? "no alignment yet" : job.reloc_skip;
  }
  if (!draw) {
    job.source = AlignmentSource::kNone;
    job.source_reason = "dropped: stale before rendering";
  } else if (current_) {
    // Checked against the lanes the live frame still shows: corrected to fit them, or rejected when it
    // contradicts them (then only the live lanes are drawn, below).
    const double pitch = job.pose.ok() ? job.pose.pose->pitch_deg : 0.0;
    const double roll = job.pose.ok() ? job.pose.pose->roll_deg : 0.0;
    const cv::Size size = job.frame->image.size();
    const LaneFusion& fusion = current_->from_prior ? prior_fusion_ : fusion_;
    if (job.carried_prior_fusion) {  // fitted already, when it was compared with this frame's own
      job.fusion = *job.carried_prior_fusion;
    } else {
      job.fusion = fusion.fuse(*current_->db_lanes, current_->H, job.live_lanes,
                               CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height), pitch,
                               roll, current_->pose.ok);
    }
    // Dropped: an alignment that contradicts the live lanes, or one from the poses they do not confirm.
    std::string drop;
    // One from the poses corrected by a recently measured GPS error may be drawn unconfirmed.
    const bool corrected_recently =
        current_->from_corrected_pose &&
        current_->offset_sigma_m < gps_offset_.options().draw_unconfirmed_below_m &&
        job.fusion.decision == FusionDecision::kUnchecked;
    if (current_->from_prior && job.fusion.decision != FusionDecision::kConfirmed && !corrected_recently)
      drop = "alignment from the poses not confirmed by the live lanes (" +
             std::string(toString(job.fusion.decision)) + ", agreement ";
    else if (job.fusion.decision == FusionDecision::kRejected)
      drop = "alignment contradicts the live lanes (agreement ";
    if (!drop.empty()) {
      job.source = AlignmentSource::kNone;
      job.source_reason = drop + std::to_string(job.fusion.agreement_after) + ")";
      current_.reset();
      state_.reset();
      job.overlay = job.frame->image.clone();
      job.visibility = gate_.assess(job.live_lanes, {}, 0.0);
    } else {
      if (job.fusion.corrected && job.fusion.decision == FusionDecision::kConfirmed)
        current_->H = job.fusion.H;  // measured on this frame: carried on from here
      if (current_->from_prior && job.fusion.decision == FusionDecision::kConfirmed)
        current_->prior_confirmed = true;  // (unconfirmed ones are dropped above, or drawn as corrected)
      measureGpsOffset(job, t_s);
      job.used = current_;
      job.lanes = projector_.project(*current_->db_lanes, job.fusion.H, size);
      job.overlay = overlay_.render(job.frame->image, current_->db->view.image, job.fusion.H, job.lanes);
      job.confidence = current_->confidence;
      if (tracking) {
        // The overlay fades as the confidence decays (it stops when the alignment is lost, above).
        job.confidence = state_.confidence();
        job.opacity = state_.opacity();
        if (job.opacity < 1.0)
          cv::addWeighted(job.overlay, job.opacity, job.frame->image, 1.0 - job.opacity, 0.0, job.overlay);
      }
      job.visibility = gate_.assess(job.live_lanes, job.lanes.lanes, current_->confidence);
    }
  } else {
    job.overlay = job.frame->image.clone();
    job.visibility = gate_.assess(job.live_lanes, {}, 0.0);
  }
  // Where the camera still sees paint of its own (fog, dusk), its lanes are drawn too: the database lanes
  // add what it cannot see, they do not replace what it can.
  // With no alignment drawn, the live lanes are all there is: drawn whatever their amount, so the result is
  // never worse than live-only detection.
  if (draw && cfg_.pipeline.merge_live_lanes && (job.visibility.live_lanes_visible || !job.used) &&
      !job.live_lanes.marker_mask.empty()) {
    // With an alignment drawn, the live markings other than lane lines only near the projected paint.
    const cv::Mat live =
        job.used && !job.lanes.marker_mask.empty()
            ? liveMarkingsNear(job.live_lanes, job.lanes.marker_mask, cfg_.pipeline.live_markings_near_px)
            : job.live_lanes.marker_mask;
    if (job.lanes.marker_mask.empty()) {
      job.lanes.marker_mask = live.clone();
    } else {
      cv::bitwise_or(job.lanes.marker_mask, live, job.lanes.marker_mask);
    }
    overlay_.drawLines(job.overlay, job.live_lanes.lanes);
  }
  if (tracking) {
    if (!job.used) {
      job.confidence = 0;
      job.opacity = 0;
    }
    // Tracking holds (the relocalizer may wait for its schedule) while it measures with confidence.
    tracking_holds_.store(job.used && job.source != AlignmentSource::kPredicted && !job.used->from_prior &&
                              job.confidence >= cfg_.track.reloc_check_confidence,
                          std::memory_order_release);
    if (job.tracked) stats_.record("track", job.track.time_ms);
  }
  if (gps_offset_.options().enabled && job.pose.ok() && gps_offset_.active(t_s)) {
    job.gps_lateral_m = gps_offset_.lateralM(t_s, *job.pose.pose);
    job.gps_heading_deg = gps_offset_.headingDeg(t_s, *job.pose.pose);
    job.gps_sigma_m = gps_offset_.sigmaM(t_s, *job.pose.pose);
  }
  job.latency_ms["render"] = sw.ms();
  stats_.record(latency_keys_[static_cast<int>(Stage::kRender)], job.latency_ms["render"]);
}

bool Pipeline::keepCarriedPrior(FrameJob& job, const Alignment& fresh) {
  const double margin = prior_.options().keep_carried_margin;
  if (margin < 0 || !fresh.from_prior || !current_ || !current_->from_prior || !current_->prior_confirmed ||
      !fresh.db_lanes || !current_->db_lanes)
    return false;
  const cv::Size size = job.frame->image.size();
  const CameraIntrinsics cam = CameraIntrinsics::fromFov(shape_.fov_deg, size.width, size.height);
  const double pitch = job.pose.ok() ? job.pose.pose->pitch_deg : 0.0;
  const double roll = job.pose.ok() ? job.pose.pose->roll_deg : 0.0;
  LaneFusionResult carried =
      prior_fusion_.fuse(*current_->db_lanes, current_->H, job.live_lanes, cam, pitch, roll);
  if (carried.decision != FusionDecision::kConfirmed) return false;
  const LaneFusionResult own = prior_fusion_.fuse(*fresh.db_lanes, fresh.H, job.live_lanes, cam, pitch, roll);
  if (own.decision == FusionDecision::kConfirmed && own.agreement_after >= carried.agreement_after + margin)
    return false;
  job.source_reason = "alignment from the poses of frame " + std::to_string(current_->seq) +
                      ", carried (agreement " + formatNumber(carried.agreement_after) +
                      ", this frame's own " + formatNumber(own.agreement_after) + ")";
  job.carried_prior_fusion = std::move(carried);
  return true;
}

bool Pipeline::acceptRelocalization(FrameJob& job, const Alignment& a) {
  const AlignmentTrackerOptions& o = cfg_.track;
  if (!(o.reloc_consistency_px > 0) || !current_ || current_->from_prior || a.from_prior) return true;
  if (state_.confidence() < o.reloc_check_confidence) {
    job.reloc_decision = "accepted: the tracked state is not confident";
    return true;
  }
  if (a.db->view.key != current_->db->view.key) {
    job.reloc_decision = "accepted: another database view";
    return true;
  }
  const double shift = tracker_.roadShift(a.H, current_->H, a.db->view.image.size());
  if (shift <= o.reloc_consistency_px) {
    job.reloc_decision = "accepted: consistent with tracking (" + formatNumber(shift) + " px)";
    return true;
  }
  tracker_.setFrame(job.frame->seq, job.frame->image);
  const double by_reloc = tracker_.score(a.db->view.key, a.db->view.image, a.H);
  const double by_track = tracker_.score(current_->db->view.key, current_->db->view.image, current_->H);
  const std::string figures = "(" + formatNumber(shift) + " px from tracking; score " +
                              formatNumber(by_reloc) + " vs " + formatNumber(by_track) + ")";
  if (by_reloc >= by_track + o.reloc_better_margin) {
    job.reloc_decision = "accepted: clearly better than tracking " + figures;
    return true;
  }
  job.reloc_decision = "refused: inconsistent with tracking " + figures;
  return false;
}

bool Pipeline::trackCurrent(FrameJob& job, bool motion_lost) {
  const std::uint64_t seq = job.frame->seq;
  const double t_s = nsToS(job.frame->t_media_ns);
  const AlignmentTrackerOptions& o = cfg_.track;
  if (!current_->from_prior) {
    tracker_.setFrame(seq, job.frame->image);
    job.track = tracker_.track(current_->db->view.key, current_->db->view.image, current_->H);
    job.tracked = true;
    if (job.track.ok) {
      current_->H = job.track.H;
      current_->measured_seq = seq;
      // Quality 0.5 (the fading threshold by default) at min_correlation, 1 at a perfect correlation.
      const double q = 0.5 + 0.5 * std::clamp((job.track.correlation - o.min_correlation) /
                                                  std::max(1e-6, 1.0 - o.min_correlation),
                                              0.0, 1.0);
      state_.measured(t_s, q);
      job.source = AlignmentSource::kTracked;
      job.source_reason = "alignment of frame " + std::to_string(current_->seq) + ", tracked";
      return true;
    }
  }
  const double conf = state_.predicted(t_s);
  const std::string why =
      job.tracked ? "tracking failed: " + job.track.reason : "from the poses, not tracked";
  if (motion_lost || !state_.usable()) {
    job.source_reason = motion_lost ? "motion lost: " + job.motion.reason + "; " + why
                                    : "tracking lost (confidence " + formatNumber(conf) + "): " + why;
    current_.reset();
    state_.reset();
    return false;
  }
  job.source = AlignmentSource::kPredicted;
  job.source_reason = "alignment of frame " + std::to_string(current_->seq) + ", predicted since frame " +
                      std::to_string(current_->measured_seq) + " (" + why + ")";
  return true;
}

}  // namespace sd
