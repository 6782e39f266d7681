%YAML:1.0
---
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.1587735644597926e+03, 0., 6.6965451636192586e+02, 0.,
       1.1540754755641431e+03, 3.8808345926756965e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.5682103192753597e-01, 4.3631310958805777e-02,
       -6.8798456083074869e-04, 1.2642565914954877e-04,
       -1.1543396475570222e-01 ]
rms_reprojection_error_px: 8.5286559910700377e-01
images_used: 15
images_skipped: 5
