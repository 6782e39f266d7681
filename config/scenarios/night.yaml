%YAML:1.0
---
# Night: headlight cone, street lights, lit windows, sensor noise and a little motion blur.
conditions:
  night: 0.85
  headlights: 1.0
  street_lights: 1.0
  noise_sigma: 6.0
  motion_blur_px: 3.0
  jpeg_quality: 80
