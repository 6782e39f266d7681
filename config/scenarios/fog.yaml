%YAML:1.0
---
# Fog: contrast falls with depth (visibility about 30 m at this strength).
conditions:
  fog: 0.8
  fog_visibility_m: 25
  noise_sigma: 2.0
  jpeg_quality: 85
