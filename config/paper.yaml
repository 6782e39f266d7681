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

matcher:
  # Sec. "Feature-based Matching": Harris corners, each a minimum distance from the others
  detector: gftt
  max_corners: 1000            # original code: goodFeaturesToTrack, up to 1000 corners
  quality_level: 0.01          # original code
  min_distance_px: 5.0         # original code
  use_harris: 1                # Sec. "Feature-based Matching": Harris corner detector
  blur_ksize: 5                # original code: 5x5 Gaussian blur before detection
  working_scale: 1.0           # full resolution
  ratio: 0.7                   # Sec. "Feature-based Matching": "a minimum of 30 percent reduction in distance"
  cross_check: 1               # Sec. "Feature-based Matching": matching run again in the reverse direction
  ransac_threshold_px: 3.5     # original code, early version (Sec. "Feature-based Matching": RANSAC homography)
  ransac_max_iters: 2000       # OpenCV's findHomography default
  ransac_confidence: 0.995     # OpenCV's findHomography default
  min_matches: 4               # a homography needs 4 points
  grid_cells: 0                # the later code's 7x7 second pass is not in the paper
  grid_max_per_cell: 40

search:
  grid_size: 3                 # Sec. "Performance": "The search grid size is 3x3"
  grid_step_deg: 0.0001        # original code: +-0.0001 deg in latitude and longitude
  # Sec. "Feature-based Matching": binary search for heading, then pitch
  angle_search: bisection
  heading_range_deg: 5.0       # Sec. "Feature-based Matching": 150 deg -> search 145..155
  heading_steps: 5             # Sec. "Performance": 5 iterations for heading
  pitch_range_deg: 5.0         # original code: [p-5, p+5]
  pitch_steps: 5               # Sec. "Performance": 5 iterations for pitch
  min_inliers: 4               # the paper takes the maximum, whatever it is; 4 makes a homography
  parallel: 1                  # Sec. "Performance": the grid runs concurrently (OpenMP there, TBB here)

ecc:
  enabled: 1                   # Sec. "Pixel-based Matching": ECC refinement after feature matching
  max_iterations: 50           # Sec. "Performance": "The maximum iteration of the ECC ... is set to 50"
  epsilon: 1.0e-10             # original code
  window_px: 41                # Sec. "Evaluation 2": a 41x41 window centred at each matched feature point
  gauss_filt_size: 1           # OpenCV 3's ECC, which the authors used, had no pre-filter
  working_scale: 1.0           # full resolution
  pyramid_levels: 1            # single level
  max_corner_shift_px: 0       # the paper accepts whatever ECC returns
  min_correlation: 0.0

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
