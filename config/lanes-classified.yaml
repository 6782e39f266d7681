%YAML:1.0
# The classifying lane detector of issue 7 (lanes section only; every other section keeps its built-in
# default). Not in config/default.yaml yet: on clear synthetic frames it finds far more of the lines (lane-line
# F1 @3px 0.870 live / 0.947 database views, test_sim_lanes), but on the real udacity-advanced test1 frame
# (bright concrete) its precision falls to 0.37 against the hand-made truth, below test_real_pairs' floor.
# Use it with: --config config/default.yaml --set ... (each key below), or measure it with test_sim_lanes.
lanes:
  # issue 7: paint stands out of the road within a square window that scales with the row (a quarter of the
  # width at the bottom row); stop lines, crosswalks, arrows and words are classified and drawn, never lanes;
  # far dashes join their line; one dash of a dashed line is a lane when it runs to the lines' vanishing point
  tophat_width: 0.25
  tophat_per_row: true
  tophat_square: true
  classify_markings: true
  attach_far_paint: true
  short_lines: true
  # a camera in its lane sees the edge lines at 75-81 deg from vertical
  max_lane_angle_deg: 80
  max_lanes: 8
