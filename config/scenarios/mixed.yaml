%YAML:1.0
---
# Everything a little: worn paint, light snow, dusk with rain, glare, fog, noise, JPEG and motion blur.
conditions:
  wear: 0.6
  snow: 0.3
  night: 0.35
  rain: 0.5
  glare: 0.3
  fog: 0.3
  noise_sigma: 4.0
  jpeg_quality: 80
  motion_blur_px: 2.0
  warmth: 0.4
  sun_elevation_deg: 15
  sun_azimuth_deg: 250
gps:
  sigma_m: 5.0
  dropout_rate: 0.05
