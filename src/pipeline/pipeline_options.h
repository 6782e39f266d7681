#pragma once
// Options of the pipeline drivers (gate, age limit, relocalization policy).
#include <string>

namespace sd {

struct PipelineOptions {
  int max_in_flight = 3;             ///< frames admitted past the gate at once
  double max_age_ms = 250;           ///< real-time: no costly stage starts on a frame older than this
  int relocalize_every = 1;          ///< lossless: relocalize every n-th frame with a pose (others propagate)
  double inject_score_delay_ms = 0;  ///< testing: extra time spent in the scoring stage, per frame
  /// testing: extra time spent in the analysis stage (on the frame path), per frame: makes frames queue
  double inject_analyze_delay_ms = 0;
  /// testing: extra time spent in the render stage, per frame: analysis runs ahead of rendering
  double inject_render_delay_ms = 0;
  /// testing: extra time spent reading (decoding) each frame, inside the frame's latency
  double inject_read_delay_ms = 0;
  /// testing: the stage that throws, once (lossless: on frame inject_fault_frame itself; real time: on the
  /// first frame at or after it to reach the stage): capture (the frame source), pose, analyze, score, ecc
  /// or render; empty: none
  std::string inject_fault_stage;
  int inject_fault_frame = -1;  ///< testing: the first frame (seq) inject_fault_stage may throw on; -1: none
  int lossless_reloc_concurrency = 2;  ///< lossless graph: frames relocalized at once
  bool merge_live_lanes = true;  ///< also draw the lanes detected on the live frame where it shows paint
  /// With an alignment drawn, the live frame's markings other than lane lines (stop lines, crosswalks,
  /// arrows, words) are merged only within this many pixels of the paint projected from the clear view: a
  /// marking the camera sees is where the clear view has one too (a crosswalk under the headlights), while a
  /// patch of snow or glare that passes for a stop line is not. < 0: all of them (no check). Without an
  /// alignment everything the live frame shows is drawn either way.
  double live_markings_near_px = -1;
  bool write_masks = true;  ///< write each frame's drawn lane mask (PNG) for `safedrive eval`

  template <class V>
  void visit(V& v) {
    v("max_in_flight", max_in_flight);
    v("max_age_ms", max_age_ms);
    v("relocalize_every", relocalize_every);
    v("inject_score_delay_ms", inject_score_delay_ms);
    v("inject_analyze_delay_ms", inject_analyze_delay_ms);
    v("inject_render_delay_ms", inject_render_delay_ms);
    v("inject_read_delay_ms", inject_read_delay_ms);
    v("inject_fault_stage", inject_fault_stage);
    v("inject_fault_frame", inject_fault_frame);
    v("lossless_reloc_concurrency", lossless_reloc_concurrency);
    v("merge_live_lanes", merge_live_lanes);
    v("live_markings_near_px", live_markings_near_px);
    v("write_masks", write_masks);
  }
  std::string check() const;
};

}  // namespace sd
