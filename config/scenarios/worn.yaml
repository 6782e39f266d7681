%YAML:1.0
---
# Years later: the lane paint is worn off almost everywhere; later in the day, a slightly noisy phone camera.
conditions:
  wear: 0.95
  exposure: 0.92
  sun_elevation_deg: 35
  sun_azimuth_deg: 230
  noise_sigma: 2.0
  jpeg_quality: 85
