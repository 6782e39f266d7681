%YAML:1.0
---
# Dense fog: contrast falls with depth (extinction 3 * fog / fog_visibility_m = 0.2 per metre), dim overcast light.
conditions:
  fog: 1.0
  fog_visibility_m: 15
  exposure: 0.9
  noise_sigma: 2.0
  jpeg_quality: 85
