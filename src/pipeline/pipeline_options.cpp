#include "pipeline/pipeline_options.h"

namespace sd {

std::string PipelineOptions::check() const {
  if (max_in_flight < 1 || max_in_flight > 64) return "max_in_flight must be in [1, 64]";
  if (!(max_age_ms > 0)) return "max_age_ms must be > 0";
  if (relocalize_every < 1) return "relocalize_every must be >= 1";
  if (!(live_markings_near_px <= 100)) return "live_markings_near_px must be <= 100 (< 0: no check)";
  if (!(inject_score_delay_ms >= 0)) return "inject_score_delay_ms must be >= 0";
  if (!(inject_analyze_delay_ms >= 0)) return "inject_analyze_delay_ms must be >= 0";
  if (!(inject_render_delay_ms >= 0)) return "inject_render_delay_ms must be >= 0";
  if (!(inject_read_delay_ms >= 0)) return "inject_read_delay_ms must be >= 0";
  if (!inject_fault_stage.empty() && inject_fault_stage != "capture" && inject_fault_stage != "pose" &&
      inject_fault_stage != "analyze" && inject_fault_stage != "score" && inject_fault_stage != "ecc" &&
      inject_fault_stage != "render")
    return "inject_fault_stage must be empty, capture, pose, analyze, score, ecc or render (got \"" +
           inject_fault_stage + "\")";
  if (inject_fault_frame < -1) return "inject_fault_frame must be >= -1";
  if (lossless_reloc_concurrency < 1 || lossless_reloc_concurrency > 16)
    return "lossless_reloc_concurrency must be in [1, 16]";
  return {};
}

}  // namespace sd
