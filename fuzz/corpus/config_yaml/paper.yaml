%YAML:1.0
# The paper's method, parameter for parameter: Sattar & Mo, "SafeDrive" (../shared/reference/safedrive-paper.tex),
# with the authors' own constants where the paper gives none (../shared/reference/original-code.md).
# Keep this file faithful so the paper's method can always be measured beside ours (config/default.yaml).

camera:
  hfov_deg: 60.0               # not in the paper; the live camera's field of view (set per camera)
  calibration: ""

folder:
  max_distance_m: 30.0         # not in the paper: database images farther than this are not candidates
  max_heading_diff_deg: 60.0
  cache_mb: 512.0
  snap_angle_deg: 0.0

matcher:
  # paper "Feature-based Matching": Harris corners a minimum distance apart; original code: goodFeaturesToTrack
  detector: gftt
  # unused with detector gftt
  fast_threshold: 20
  # original code: up to 1000 corners
  max_corners: 1000
  # original code: quality 0.01
  quality_level: 0.01
  # original code: minimum distance 5 px
  min_distance_px: 5
  # paper "Feature-based Matching": Harris corner detector
  use_harris: true
  # original code: 5x5 Gaussian blur before detection
  blur_ksize: 5
  # original code: full-size images
  working_scale: 1.0
  # original code: ORB descriptors on the GFTT points, no orientation
  oriented: false
  # original code: ORB computed on the unblurred image
  describe_blurred: false
  # paper "Feature-based Matching": 30 % distance reduction
  ratio: 0.7
  # paper "Feature-based Matching": matching run again in reverse; original code: cross-check
  cross_check: true
  # original code: BruteForce-Hamming, k=2 both ways (the fused matcher gives the same matches, faster)
  fused_knn: false
  # original code: 3.5 px in the early version (7 px later)
  ransac_threshold_px: 3.5
  # original code: findHomography RANSAC (OpenCV default)
  ransac_max_iters: 2000
  ransac_confidence: 0.995
  # not in the paper: off
  guided_radius_px: 0
  guided_max_distance: 96
  # original code defect "no guard for fewer than 4 matches": the minimum a homography needs
  min_matches: 4
  # original code: second pass over a 7x7 grid keeping the best 40 matches per cell
  grid_cells: 7
  grid_max_per_cell: 40
  # original code defect (no sanity check on the homography): reject more than 4x scale
  max_scale_change: 4.0
  # not in the paper (no photometric normalisation, no detection mask, no second tier): off
  gamma_dark_mean: 0
  gamma_target_mean: 110
  clahe_clip_limit: 0
  clahe_tiles: 8
  denoise_ksize: 0
  road_mask: false
  road_mask_top: 0.55
  road_mask_top_width: 0.3
  road_mask_bottom_width: 1.2
  bonnet_fraction: 0.0
  fast_tier_normalised: true
  fast_tier_masked: true
  robust_tier: none
  robust_below_inliers: 0
  robust_max_features: 1000
  robust_working_scale: 1.0
  robust_ratio: 0.8
  robust_threshold: 0
  robust_max_shift: 0

search:
  grid_size: 3                 # Sec. "Performance": "The search grid size is 3x3"
  grid_step_m: 0               # the original code's grid is in raw degrees, not metres
  grid_step_deg: 0.0001        # original code: +-0.0001 deg in latitude and longitude
  # Sec. "Feature-based Matching": binary search for heading, then pitch
  angle_search: bisection
  heading_range_deg: 5.0       # Sec. "Feature-based Matching": 150 deg -> search 145..155
  heading_steps: 5             # Sec. "Performance": 5 iterations for heading
  pitch_range_deg: 5.0         # original code: [p-5, p+5]
  pitch_steps: 5               # Sec. "Performance": 5 iterations for pitch
  min_inliers: 4               # the paper takes the maximum, whatever it is; 4 makes a homography
  parallel: 1                  # Sec. "Performance": the grid runs concurrently (OpenMP there, TBB here)

shared:
  # the paper keeps every window around a matched point
  min_ncc: 0.0
  window_px: 41

ecc:
  # paper "Pixel-based Matching": ECC refinement
  enabled: true
  # paper "Performance": 50 iterations
  max_iterations: 50
  # original code: eps 1e-10
  epsilon: 1.0e-10
  # paper "Evaluation 2": a 41x41 window at each matched point
  window_px: 41
  # original code: OpenCV 3 findTransformECC, whose Gaussian filter was a fixed 5x5
  gauss_filt_size: 5
  # original code: full-size images, one findTransformECC call
  working_scale: 1.0
  pyramid_levels: 1
  # original code: no check on the result
  max_corner_shift_px: 0
  min_correlation: 0.0
  verify_full_res: false
  min_gain: 0.0

relative_pose:
  # the paper has no metric pose: the feature/ECC homography draws the lanes
  enabled: false

road_plane:
  # not in the paper: one homography for the whole scene
  enabled: false

lanes:
  roi_top_fraction: 0.5        # original code: bottom half of the image
  roi_bottom_fraction: 1.0
  white_lo: [180, 180, 190]    # Sec. "Lane Marker Detection": white (180,180,190)-(255,255,255), BGR in the code
  white_hi: [255, 255, 255]
  yellow_lo: [0, 150, 170]     # Sec. "Lane Marker Detection": yellow (0,150,170)-(150,255,255), BGR in the code
  yellow_hi: [150, 255, 255]
  blur_ksize: 3                # original code: GaussianBlur(mask, Size(3,3), 2, 2) of each colour mask
  blur_sigma: 2.0
  canny_low: 50.0              # original code: Canny(mask, 50, 400, 3)
  canny_high: 400.0
  # Canny on the colour mask, as the original code
  canny_input: mask
  tophat_width: 0              # the paper has no contrast test and no blob filtering (the next keys are off)
  tophat_per_row: false
  tophat_square: false
  # the paper keeps every colour blob as paint and classifies none
  classify_markings: false
  attach_far_paint: false
  short_lines: false
  min_contrast: 20
  support_radius_px: 2
  min_edge_support: 0
  min_component_px: 0
  max_marker_width: 0
  min_elongation: 0
  max_lane_angle_deg: 90
  # every colour pixel of the road region is marker paint
  mask_lanes_only: false
  join_tolerance: 0.04         # polylines are not in the paper; these only shape the drawn lines
  join_angle_deg: 15
  poly_degree: 2
  min_lane_span: 0.15
  min_lane_area: 0.0002
  max_lane_blobs: 100
  max_lanes: 6
  extend_to_bottom: true
  polyline_step_px: 10

fusion:
  # the paper draws the projected lanes as they are (no check against the live frame)
  enabled: false

prior:
  # the paper draws nothing where no database view matches
  enabled: false

projector:
  vicinity_px: 5               # original code: blur(edges, Size(10,10)) is non-zero up to 5 px from an edge
  # only the outline vicinity was pasted
  paste_interior: false

overlay:
  # Sec. "Lane Marker Detection": "all pixels in the vicinity of the lane marker outline are projected"
  paste_pixels: true
  # the paper shows pasted pixels only
  draw_polylines: false
  line_thickness: 2
  border_px: 1
