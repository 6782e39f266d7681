#include "pipeline/run_sinks.h"

#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "pipeline/display_sink.h"
#include "pipeline/json_out.h"

namespace sd {

namespace fs = std::filesystem;

RunSinks::RunSinks(const std::string& out_dir, double fps, bool write_masks)
    : dir_(out_dir), fps_(fps > 0 ? fps : 25.0), write_masks_(write_masks), jsonl_([&] {
        std::error_code ec;
        fs::create_directories(out_dir, ec);
        if (ec) throw std::runtime_error(out_dir + ": cannot create output folder: " + ec.message());
        if (write_masks) fs::create_directories(fs::path(out_dir) / "masks", ec);
        return (fs::path(out_dir) / "frames.jsonl").string();
      }()) {}

nlohmann::json RunSinks::frameJson(const FrameJob& job, const std::string& mask_rel) {
  const Frame& f = *job.frame;
  nlohmann::json j;
  j["frame"] = f.seq;
  j["t_s"] = nsToS(f.t_media_ns);
  j["status"] = "processed";
  if (job.pose.ok()) {
    j["pose"] = toJson(*job.pose.pose);
    j["pose"]["extrapolated"] = job.pose.extrapolated;
  } else {
    j["pose"] = nullptr;
    j["pose_reason"] = job.pose.reason;
  }
  j["source"] = toString(job.source);
  j["confidence"] = job.confidence;
  if (!job.source_reason.empty()) j["source_reason"] = job.source_reason;
  j["relocalized_here"] = job.alignment.has_value();
  if (!job.reloc_skip.empty()) j["relocalization"] = job.reloc_skip;
  if (!job.reloc_decision.empty()) j["relocalization_decision"] = job.reloc_decision;
  if (job.tracked) {
    j["track"] = {
        {"ok", job.track.ok}, {"correlation", job.track.correlation}, {"shift_px", job.track.shift_px}};
    if (!job.track.ok) j["track"]["reason"] = job.track.reason;
  }
  if (job.used) {
    const Alignment& a = *job.used;
    nlohmann::json c = toJson(a.db->view.pose);
    c["file"] = a.db->view.source;
    c["key"] = a.db->view.key;
    j["candidate"] = c;
    j["aligned_on_frame"] = a.seq;
    j["measured_on_frame"] = a.measured_seq;
    j["opacity"] = job.opacity;
    j["aligned_by"] = a.from_prior ? (a.from_corrected_pose ? "corrected poses" : "poses") : "features";
    j["reanchored"] = a.reanchored;
    j["H"] = toJson(job.fusion.H);  // as drawn: after the fit to the live lanes
    j["inliers"] = a.inliers;
    if (!a.pose.reason.empty() || a.pose.ok) {
      j["relative_pose"] = toJson(a.pose);
      j["relative_pose"].erase("time_ms");  // in latency_ms: the rest of the line is the same every run
    }
    j["ecc_correlation"] = a.ecc_refined ? nlohmann::json(a.ecc_correlation) : nlohmann::json(nullptr);
    if (!a.age_at_start_ms.empty()) j["aligned_age_at_start_ms"] = a.age_at_start_ms;
  } else {
    j["candidate"] = nullptr;
    j["H"] = nullptr;
  }
  nlohmann::json lanes = toJson(job.lanes.lanes);
  for (size_t i = 0; i < lanes.size() && i < job.visibility.lanes.size(); ++i) {
    lanes[i]["source"] = job.visibility.lanes[i].source;
    lanes[i]["confidence"] = job.visibility.lanes[i].confidence;
  }
  j["lanes"] = lanes;
  if (job.fusion.decision != FusionDecision::kDisabled) {
    j["fusion"] = toJson(job.fusion);
    j["fusion"].erase("time_ms");  // part of the render latency
  }
  if (job.gps_sigma_m > 0 || job.measured_pose) {
    // The GPS error estimate after this frame, and what this frame's alignment measured.
    nlohmann::json g = {
        {"lateral_m", job.gps_lateral_m}, {"heading_deg", job.gps_heading_deg}, {"sigma_m", job.gps_sigma_m}};
    if (job.measured_pose) {
      g["measured"] = job.measured_pose->ok;
      if (job.measured_pose->ok) {
        g["implied_pose"] = toJson(job.measured_pose->pose);
      } else {
        g["reason"] = job.measured_pose->reason;
      }
      g["implied_height_m"] = job.measured_pose->height_m;
    }
    j["gps_offset"] = g;
  }
  j["live_lanes_visible"] = job.visibility.live_lanes_visible;
  j["live_marker_px"] = job.visibility.live_marker_px;
  j["live_lanes"] = toJson(job.live_lanes.lanes);
  j["lane_mask"] = mask_rel.empty() ? nlohmann::json(nullptr) : nlohmann::json(mask_rel);
  j["latency_ms"] = job.latency_ms;
  if (!job.age_at_start_ms.empty()) j["age_at_start_ms"] = job.age_at_start_ms;
  return j;
}

void RunSinks::writeFrame(const FrameJob& job) {
  std::string mask_rel;
  if (write_masks_ && !job.lanes.marker_mask.empty()) {
    char name[32];
    std::snprintf(name, sizeof name, "masks/%06llu.png", static_cast<unsigned long long>(job.frame->seq));
    mask_rel = name;
    try {
      if (!cv::imwrite((fs::path(dir_) / mask_rel).string(), job.lanes.marker_mask) && error_.empty())
        error_ = (fs::path(dir_) / mask_rel).string() + ": cannot write";
    } catch (const cv::Exception& e) {
      if (error_.empty()) error_ = mask_rel + ": " + e.what();
    }
  }
  if (!jsonl_.write(frameJson(job, mask_rel)) && error_.empty()) error_ = jsonl_.error();
  if (!job.overlay.empty()) {
    if (!video_) {
      try {
        video_ = std::make_unique<VideoWriter>((fs::path(dir_) / "overlay.mp4").string(), fps_,
                                               job.overlay.size());
      } catch (const std::exception& e) {
        if (error_.empty()) error_ = e.what();
      }
    }
    if (video_ && !video_->write(job.overlay) && error_.empty()) error_ = video_->error();
  }
  if (display_) display_->offer(job);
}

void RunSinks::writeDropped(const Frame& frame, DropReason reason) {
  nlohmann::json j = {{"frame", frame.seq},  {"t_s", nsToS(frame.t_media_ns)},
                      {"status", "dropped"}, {"drop_reason", toString(reason)},
                      {"source", "none"},    {"lane_mask", nullptr},
                      {"candidate", nullptr}};
  if (!jsonl_.write(j) && error_.empty()) error_ = jsonl_.error();
}

void RunSinks::writeFailed(const FrameJob& job) {
  const Frame& f = *job.frame;
  nlohmann::json j = {
      {"frame", f.seq},       {"t_s", nsToS(f.t_media_ns)},
      {"status", "failed"},   {"failed_stage", job.failed_stage ? toString(*job.failed_stage) : "?"},
      {"error", job.failure}, {"source", "none"},
      {"lane_mask", nullptr}, {"candidate", nullptr}};
  if (!jsonl_.write(j) && error_.empty()) error_ = jsonl_.error();
}

void RunSinks::close() {
  if (video_) video_->close();
}

}  // namespace sd
