%YAML:1.0
# SafeDrive's own settings, tuned for speed and accuracy (measured: README "Figures"). config/paper.yaml is the
# paper's method, parameter for parameter, to measure beside it. Every section and key here maps onto a stage's
# options struct (src/stages/*.h); an unknown key is an error. Comments stand on their own lines: OpenCV's YAML
# reader keeps a comment that follows a word value as part of the value.

camera:
  # horizontal field of view of the live camera (or give a calibration file)
  hfov_deg: 60.0
  calibration: ""

folder:
  # database images farther than this from a request are not candidates
  max_distance_m: 30.0
  max_heading_diff_deg: 60.0
  cache_mb: 512.0
  # a request within 10 deg of a stored view keeps its angles: the homography absorbs the rotation, and the
  # view's key stays the same from frame to frame, so the prefetch cache hits
  snap_angle_deg: 10.0

matcher:
  # Harris corners (GFTT) at full size: half size loses the few corners a highway scene has (real pair test)
  detector: gftt
  fast_threshold: 20
  max_corners: 500
  quality_level: 0.01
  min_distance_px: 5
  use_harris: true
  blur_ksize: 3
  working_scale: 1.0
  # ORB orientation: the paper's unoriented descriptors fail on rotated views (graf)
  oriented: true
  describe_blurred: true
  ratio: 0.9
  cross_check: true
  # both directions' 2-NN in one pass: the same matches as BFMatcher, about 10x faster
  fused_knn: true
  ransac_threshold_px: 3.0
  ransac_max_iters: 500
  ransac_confidence: 0.995
  # guided re-matching near the first homography's prediction
  guided_radius_px: 4.0
  guided_max_distance: 96
  # least-squares refit on the inliers within 1 px: exact correspondences give an exact homography
  refit_threshold_px: 1.0
  # 4 lets a random 4-point fit between noise and an image through
  min_matches: 10
  grid_cells: 0
  grid_max_per_cell: 40
  max_scale_change: 4.0
  # photometric normalisation before detection and description, the same on live and database images:
  # a 5x5 median (noise, rain streaks, snow flakes), a gamma for dark frames (mean grey below 70 brought to
  # 110), then CLAHE on the luminance
  denoise_ksize: 5
  gamma_dark_mean: 70
  gamma_target_mean: 110
  clahe_clip_limit: 2.0
  clahe_tiles: 8
  # no features from the road in front of the car (degraded: snow, wet, dark) or from the bonnet
  road_mask: true
  road_mask_top: 0.55
  road_mask_top_width: 0.3
  road_mask_bottom_width: 1.2
  bonnet_fraction: 0.0
  # the fast tier keeps the images as they are (road texture aligns the lanes on clear and worn frames:
  # with normalisation and mask on it, sim worn F1 @5px 0.80 -> 0.74, real pairs 0.77 -> 0.51); only the robust
  # tier, which runs when no candidate passes the fast one, sees the normalised and masked images
  fast_tier_normalised: false
  fast_tier_masked: false
  # robust second tier when no candidate's fast tier finds 10 inliers: SIFT with RootSIFT descriptors at full
  # size (half size loses frames at night and in mixed weather), up to 2000 keypoints down to contrast 0.02,
  # matches within 15 % of the image width of the same position (the view is asked for at the guessed
  # heading), pooled with the ORB matches (bench_robust --oracle, mixed seeds 1-5: 31/40 frames aligned,
  # against 19/40 with 1000 keypoints, contrast 0.04 and no shift limit, and 0/40 with the previous settings)
  robust_tier: sift
  robust_below_inliers: 10
  robust_max_features: 2000
  robust_working_scale: 1.0
  robust_ratio: 0.9
  robust_threshold: 0.02
  robust_max_shift: 0.15

search:
  grid_size: 3
  # the original code's 0.0001 deg steps (11 m by 8 m at 45 deg N, narrower east-west towards the poles);
  # grid_step_m > 0 (and grid_step_deg: 0) lays square cells out in metres instead, but 8 and 10 m cells lost
  # lane F1 on the worn drive (test_sim_align 0.861 -> 0.697 / 0.658 @5px) and need tuning across seeds first
  grid_step_m: 0
  grid_step_deg: 0.0001
  # a folder source turns a stored image by a pure rotation, which adds no content the homography cannot
  # absorb: the angle search only pays where the source renders new content (panoramas, Street View)
  angle_search: none
  heading_range_deg: 5.0
  heading_steps: 5
  pitch_range_deg: 5.0
  pitch_steps: 5
  min_inliers: 10
  # where no metric pose is found (night, mixed weather), the views 2 and 4 m ahead of and behind the chosen
  # one along the road are scored too: the grid's cells are 8-11 m apart (mixed weather: the chosen view was
  # up to 7 m from the live camera)
  along_steps: 2
  along_step_m: 2.0
  parallel: true

shared:
  # ECC only on the windows the two images share (NCC after the feature alignment)
  min_ncc: 0.9
  window_px: 41
  # ... around the inliers and on a grid that tiles the database image (one window per 40 px): ECC then weighs
  # all the shared content, not only where features matched, and does not extrapolate to the rest (graf
  # img1->img3 2.16 -> 1.32 px mean corner error; over ten matcher variants the worst 2.16 -> 1.32 px)
  grid_step_px: 40

ecc:
  enabled: true
  max_iterations: 10
  epsilon: 1.0e-3
  window_px: 41
  gauss_filt_size: 5
  # coarse to fine: a quarter, then half size
  working_scale: 0.5
  pyramid_levels: 2
  max_corner_shift_px: 30
  min_correlation: 0.3
  # keep the refinement only when it agrees better with the live frame at full size than its start
  verify_full_res: true
  # ... by a real gain: a smaller one is resampling noise, not a better alignment (evaluation 1)
  min_gain: 1.0e-3

road_plane:
  # lanes lie on the road, not on the facades that dominate the feature and ECC homographies: refit the
  # homography of the road plane (sim worn drive: lane F1 @3px 0.20 -> 0.74; real pairs 0.64 -> 0.81)
  enabled: true
  camera_height_m: 1.4
  min_range_m: 3
  max_range_m: 25
  half_width_m: 4.5
  max_lateral_m: 2
  max_longitudinal_m: 2
  working_scale: 0.5
  pyramid_levels: 3
  scan_step_px: 1
  max_iterations: 15
  min_gain: 0.02
  min_ncc: 0.2
  min_road_fraction: 0.05
  min_live_texture: 0.5
  # where no metric pose is known (real pairs, no GPS), also fit the road from the database camera's own pose
  # and keep the higher road ZNCC (test_real_pairs, median F1 @5px over all degradations at 5 / 12 / 25
  # frames: 0.676 / 0.816 / 0.635 -> 0.688 / 0.842 / 0.781)
  same_pose_start: true

lanes:
  # on a dark frame, stop lines and arrows with a ragged outline (boundary 1.15x their rectangle's perimeter
  # or more) are snow or slush the headlights light, not paint (day frames keep every marking: real words and
  # far arrows are ragged too; snow is not lit into bright patches by day). 60-frame drives, seeds 1/2/3,
  # F1@3px: mixed 0.407/0.362/0.355 -> 0.418/0.414/0.378, live-only mixed 0.289/0.231/0.248 ->
  # 0.274/0.274/0.266; clear, worn, snow, night and fog identical (their frames are not that dark); applied
  # to day frames too, snow seed 1 +0.001 but the clear live frames' marking recall 0.496 -> 0.424
  marking_max_ragged: 1.15
  # the classifying lane detector of issue 7 (every key not named keeps its built-in default): paint stands
  # out of the road within a square window that scales with the row (a quarter of the width at the bottom
  # row); stop lines, crosswalks, arrows and words are classified and drawn, never lanes; far dashes join the
  # line whose paint they lie on; one dash of a dashed line is a lane when it runs to the lines' vanishing
  # point; far lines seen only as dots (beyond an intersection, far dashes) are chains of dots on one line
  # to the vanishing point (far_chains; test_sim_lanes: clear frames, lane lines F1 @3px live 0.938 -> 0.980,
  # database views 0.960 -> 0.985; test_real_pairs' hand-made truth of 22 real frames: median F1 @5px
  # 0.796 -> 0.884), each dot thin across the chain's direction (not a number plate or a wheel), and none
  # beyond a single solid edge line (far_chain_solid_edges: the top of a barrier, rails, the other
  # carriageway; real precision 0.782 -> 0.965 on udacity-advanced test4)
  tophat_width: 0.25
  tophat_per_row: true
  tophat_square: true
  classify_markings: true
  attach_far_paint: true
  short_lines: true
  far_chains: true
  far_chain_solid_edges: true
  # beige concrete and dry grass are inside the paper's yellow range, but far less saturated than yellow
  # paint (real udacity-advanced test1/test5: precision 0.90 -> 0.97 against the hand-made truth)
  yellow_min_chroma: 0.25
  # far thin paint is blurred below white_lo (solidWhiteRight's dashes one and two lanes out peak at 170-186
  # on a road at 95): it is white paint too when every channel is at least 160, it stands 50 grey levels out
  # of a window 3 line widths across (not a patch of concrete), it is not warm (red at most 10 above blue:
  # sunlit concrete and barriers are) and it makes most of its blob (not the blurred rim of bright paint);
  # such paint is only ever a lane piece, and a far chain of it holds two dashes (not specks along a verge).
  # test_real_pairs' hand-made truth of 22 clear frames: median F1 @5px 0.884 -> 0.915, precision at least
  # 0.959 (140 instead of 160: 0.893 on test6); real pairs at 5 / 12 / 25 frames 0.793 / 0.845 / 0.826 ->
  # 0.863 / 0.883 / 0.875; 60-frame drives, seeds 1/2/3, F1@3px: fog 0.756/0.799/0.832 -> 0.773/0.816/0.843,
  # night +0.003/+0.001/+0.002, mixed 0.414/0.354/0.353 -> 0.407/0.362/0.355, clear, worn and snow unchanged
  white_strong_lo: 160
  strong_contrast: 50
  strong_window_lines: 3
  # a dark frame (mean grey below 50) is scaled to the exposure a camera's gain would give before detection:
  # the paint thresholds are absolute (test_real_pairs, live frame at 0.3 of the light: live-only F1 @5px
  # 0.000 -> 0.638; scenario mixed, seeds 1-3: 0.162 / 0.180 / 0.174 -> 0.316 / 0.309 / 0.325; night
  # unchanged, its frames are brighter)
  dark_mean: 50
  # a camera in its lane sees the edge lines at 75-81 deg from vertical
  max_lane_angle_deg: 80
  max_lanes: 8

fusion:
  # check the projected lanes against the lanes the live frame still shows (fog, dusk, headlights): fit them
  # to the live paint (lateral offset, yaw, pitch), or reject an alignment that contradicts it, so the result
  # is never worse than live-only detection
  enabled: true
  # the live frame's stop lines, crosswalks, arrows and words count in the fit only within 20 px of the clear
  # view's paint as projected: snow patches pass for stop lines and arrows and pulled the fit, a crosswalk
  # under the headlights lies near the clear view's one (with search.along_steps and
  # pipeline.live_markings_near_px: README "Per scenario")
  markings_near_px: 20
  # where no metric pose placed the live camera, the projection is shifted along the lane lines (up to 7 m
  # towards the camera, 0.5 m away) until the clear view's dashes lie on the live ones: a homography of
  # distant scenery leaves them where the database camera saw them, metres behind (real pairs 5 frames apart:
  # the dashes sat in the gaps); also on dark frames that show 100 px of paint, too few for the lateral fit
  # (test_real_pairs median F1 @5px at 5 frames 0.706 -> 0.793; fog seed 2 0.793 -> 0.799, night +0.002 to
  # +0.005 on seeds 1-2; README "Per scenario")
  along_max_m: 7.0
  along_max_ahead_m: 0.5
  along_min_live_px: 100

prior:
  # where no database view matches (fog hides the facades; rain and glare at night leave too few corners),
  # the nearest view's road plane from the poses alone (GPS position, heading, IMU pitch and roll), fitted to
  # the lane lines the live frame still shows (3 m sideways, 3 deg of yaw) and drawn only when they confirm it
  enabled: true

gps_offset:
  # Where no database view matches a frame, its alignment from the poses starts from the live camera's pose
  # as the last drawn alignments measured it, moved on by the distance the GPS says the car travelled and
  # turned as the GPS course turned since (dead_reckoning): not moved across the road with the GPS's
  # position error, which wanders by about 2 m per fix. It is drawn unconfirmed by the live lanes while the
  # reckoned position across the road is within 1 m (draw_unconfirmed_below_m), never against them.
  # 60-frame drives, seeds 1 / 2 / 3, F1@3px (2026-12-25), off -> on (without the odometer below): mixed
  # 0.418 / 0.414 / 0.378 -> 0.525 / 0.446 / 0.552, fog 0.773 / 0.816 / 0.843 -> 0.894 / 0.870 / 0.808; clear,
  # worn, snow and night identical.
  # With the heading held instead of turned with the GPS course (follow_gps_turn: 0): mixed 0.542 / 0.460 /
  # 0.406, fog 0.763 / 0.879 / 0.829 (the car yaws 2-3 deg in its lane); the GPS error as the state (mode
  # gps_error): mixed 0.430 / 0.440 / 0.378, its correction good for one fix interval only.
  # The distance is summed over the frames' GPS steps, and a step faster or slower than the last ones' median
  # by more than 3 m/s (a new fix's jump of the GPS error, 5-7 m along the road in mixed weather) counts at the
  # median speed: fog 0.894 / 0.870 / 0.808 -> 0.899 / 0.880 / 0.844, mixed 0.525 / 0.446 / 0.552 -> 0.524 /
  # 0.460 / 0.558; held-out seeds 4 / 5: fog 0.863 / 0.711 -> 0.879 / 0.746, mixed 0.433 / 0.380 -> 0.422 / 0.377.
  # The reckoned heading turns by the frames' own rotation (visual_turn: the yaw of each frame-to-frame
  # homography at the principal point, on the horizon), not by the GPS course's turn, whose fixes swing it by
  # 3-5 deg (mixed seed 2: the reckoned heading 4-8 deg off for 20 frames, 0.2-1.7 deg with the frames' turn).
  # A frame's turn counts where 5 or more of its motion inliers are above the frame's middle (scenery: in fog
  # every corner is on the near road and the turn read at the horizon is noise of 1-3 deg per frame); up to 3
  # frames in a row without one turn as the last frame that had one, then the GPS course's turn is used until
  # the next measurement. 60-frame drives, seeds 1-5 (2026-12-25, third session), without -> with: mixed
  # 0.524 / 0.460 / 0.558 / 0.422 / 0.377 -> 0.526 / 0.592 / 0.594 / 0.490 / 0.416; fog identical on all five
  # (0.899 / 0.880 / 0.844 / 0.879 / 0.746); clear, worn, snow and night identical (seeds 1-3). Without the
  # 5-point rule fog lost on three seeds (-0.023 / -0.015 / -0.018).
  enabled: true
  mode: dead_reckoning
  follow_gps_turn: 1.0
  max_speed_jump_mps: 3.0
  visual_turn: true
  visual_turn_max_gap_frames: 3
  visual_turn_min_points: 5
  # A database view matched by fewer than 12 inliers gives way to the alignment from the reckoned pose while
  # that pose is known within draw_unconfirmed_below_m across the road: on mixed seeds 1-3 the drawn matches
  # of 10-11 inliers scored F1@3px 0.24-0.48 on average against 0.5-0.7 for the reckoned frames around them.
  # 60-frame drives (2026-12-25, third session), without -> with (threshold chosen on seeds 1-3): mixed
  # 0.526 / 0.592 / 0.594 -> 0.578 / 0.625 / 0.604, held-out seeds 4 / 5 0.490 / 0.416 -> 0.592 / 0.564;
  # night 0.898 -> 0.901 on seed 1; fog (seeds 1-5), clear, worn, snow and night seeds 2-3 identical.
  prefer_reckoned_below_inliers: 12

relative_pose:
  # metric pose of the live camera: the chosen database view and a neighbour 2 m along the road triangulate
  # the facades; PnP places the live camera; the road plane at the camera height then gives the lanes, also
  # where the road shows no texture (snow) and when the database view is far ahead or behind
  enabled: true
  # the neighbour: the next stored view (`db build --every-m 2`). With 4 m the epipolar search along a
  # facade's row of windows is twice as long, repeated windows give wrong depths, and the pose of a live
  # camera just ahead of the view collapsed onto it (snow seed 1: 0.64 m off sideways, lanes F1 0.03).
  # 60-frame drives, seeds 1/2/3, F1@3px 4 m -> 2 m: snow 0.673/0.760/0.762 -> 0.862/0.767/0.781, worn
  # 0.944/0.944/0.941 -> 0.964/0.954/0.945; clear, night, fog, mixed unchanged; 3 m: snow 0.750/0.746/0.791
  baseline_m: 2.0
  # 12: where the view 2 m on is the chosen one itself or none (a store whose views lie far apart: panoramas
  # or Street View every 10 m), the neighbour is the nearest other view at 4, 6, ... m, up to 12 m. Off (0): it
  # helps the worn drive's panoramas (tools/eval_panoramas.sh --set, seeds 1/2/3 F1@3px 0.428/0.278/0.296 ->
  # 0.629/0.695/0.615; the sim folder drives unchanged) but a farther neighbour breaks the real solidWhiteRight
  # pair of test_align (mean F1@5px 0.57+ -> 0.466, frame 75: 0.086). Set it for a panorama store.
  max_baseline_m: 0
  # a view ahead of the live camera starts beyond its near road (the nearest lanes are lost); the search picks
  # the best-matching view, often 1-2 m ahead: the view 1 m behind the live camera (by the pose) replaces it
  # when it matches (worn seeds 1/2, with road_best_of_starts: F1@3px 0.835/0.748 -> 0.896/0.907)
  reanchor_back_m: 1.0
  # the road plane is fitted from the feature homography and from the pose's, the higher road ZNCC kept
  # (the feature homography's rotation can lead the fit astray: lanes 100+ px off, the pose within 5 cm)
  road_best_of_starts: true
  # night: too few ORB corners match the structure; with robust_features the SIFT features (already
  # computed by the search's robust tier, kept with each view) are triangulated and matched too, near where
  # the view's homography puts them (20 px), in one PnP that needs 16 inliers. With the 4 m neighbour its
  # poses were often a metre off sideways in mixed weather (off then); with the 2 m one, 60-frame drives,
  # seeds 1/2/3, F1@3px off -> on: night 0.826/0.817/0.833 -> 0.895/0.905/0.909, mixed 0.387/0.338/0.357 ->
  # 0.414/0.354/0.353, worn 0.964/0.954/0.945 -> 0.968/0.954/0.949, clear, snow and fog unchanged
  robust_features: true
  guide_radius_px: 20
  robust_min_inliers: 16

pose:
  # only fixes at or before each frame, predicted forward along the newest fixes' speed and turn rate, as a
  # live run has them; "smooth" (look-ahead interpolation) is for offline work only (replay --pose-mode smooth)
  mode: causal
  # Past the newest fix the pose is dead-reckoned (its speed, its heading, the turn below) and every frame is
  # still relocalized against the database around it: a 3 s outage of 1 Hz GPS (4 s between fixes) is
  # bridged. Frames past the horizon have no pose and no relocalization, only the tracked alignment.
  # 300-frame drives with gps.dropout_rate 0.15 (two outages each), F1 @3px inside the outages / around them,
  # horizon 1.5 -> 5 s (turn_horizon_s 1): worn seed 2 0.484, 0.670 -> 0.941, 0.964 (0.953, 0.941 around),
  # seed 3 0.491, 0.799 -> 0.965, 0.956; night seed 2 0.575, 0.734 -> 0.913, 0.912 (0.907, 0.844), seed 3 0.636, 0.854 -> 0.935, 0.888;
  # the demo drive's outage 0.782 -> 0.957 (0.950 around); drives without an outage are unchanged.
  extrapolation_horizon_s: 5.0
  predict_turn: true
  # The turn rate of the newest fixes is held for a fix period only: held through an outage, a rate of
  # GPS course noise turned the prediction 10-18 deg off the road (same drives, horizon 5 s, the turn held
  # throughout: worn 0.817 / 0.816 and night 0.610 / 0.771 inside the first outages; 1 s and 0.5 s alike)
  turn_horizon_s: 1.0
  max_heading_rate_deg_s: 45.0
  turn_rate_window_s: 1.0

streetview:
  # `safedrive db fetch-gsv`: Google Street View Static API (formats.md). The key is read from the
  # environment variable named here (and the optional URL signing secret from secret_env), never from a file
  base_url: "https://maps.googleapis.com/maps/api/streetview"
  key_env: SAFEDRIVE_GSV_KEY
  secret_env: SAFEDRIVE_GSV_SECRET
  radius_m: 50.0
  outdoor_only: true
  max_side_px: 640
  # nearby route points looking the same way share one view
  heading_step_deg: 5.0
  # a JPEG whose header claims more pixels is refused before decoding
  max_pixels: 4194304
  connect_timeout_s: 5.0
  total_timeout_s: 20.0
  # retries with backoff (doubling) after 5xx, 429, OVER_QUERY_LIMIT or a network error
  retries: 3
  backoff_s: 0.5
  backoff_max_s: 8.0
  licence: Google

mapillary:
  # `safedrive db fetch-mapillary`: Mapillary API v4 image search and thumbnails; the access token is read
  # from the environment variable named here
  base_url: "https://graph.mapillary.com"
  token_env: SAFEDRIVE_MAPILLARY_TOKEN
  search_radius_m: 25.0
  max_heading_diff_deg: 60.0
  max_per_point: 2
  limit: 200
  # search pages followed through the answer's paging.next link (same host only)
  max_pages: 5
  panoramas: true
  # images without camera_parameters are skipped (0) or given this fov
  default_fov_deg: 0.0
  max_pixels: 4194304
  connect_timeout_s: 5.0
  total_timeout_s: 20.0
  retries: 3
  backoff_s: 0.5
  backoff_max_s: 8.0
  licence: "CC BY-SA 4.0, Mapillary"

track:
  # Tracking of the alignment on every frame between relocalizations (issue 8): the motion-carried alignment
  # corrected by low-resolution ECC on the database view's road region. Off: measured on the worn synthetic
  # drives it measures most frames between relocalizations but draws no better lanes than the motion alone
  # (README "Figures"); relocalization runs on every frame in lossless replay.
  enabled: false

provider:
  # the network service behind an imagery store (--db STORE.sqlite) in replay, demo and align: none, gsv
  # (the streetview section) or mapillary (the mapillary section). The prefetcher offers it the positions it
  # predicts; a fill thread asks the service only where the store has no view, off the frame path, and
  # stores every view it fetches, so a second run over the same road asks nothing
  service: none
  # the store "has a view" when one lies this near, looking within this of the request
  fill_distance_m: 10.0
  fill_heading_diff_deg: 30.0
  # a cell of this size and heading sector is asked about once per run
  cell_m: 5.0
  cell_heading_deg: 30.0
  max_queued: 64
  # a failed cell is asked again after this long; failures in a row (or a quota answer) pause the asking
  retry_failed_s: 30.0
  max_consecutive_failures: 3
  pause_s: 60.0

pipeline:
  # with an alignment drawn, the live frame's markings other than lane lines are drawn only within 16 px of the
  # projected paint (lane lines always): a snow patch the detector takes for a stop line is left out, a
  # crosswalk under the headlights is kept (8 px lost night 0.001-0.005 on seeds 1-3)
  live_markings_near_px: 16
