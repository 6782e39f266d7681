%YAML:1.0
---
# Clear day for both drives: the defaults (this file only spells out the live conditions).
# The demo scenario: 300 live frames at 640x480 and 15 fps, database frames every 2 m, panoramas every 10 m.
conditions:
  wear: 0
  snow: 0
  night: 0
  fog: 0
  rain: 0
  glare: 0
  noise_sigma: 1.0
  jpeg_quality: 0
