%YAML:1.0
---
# Snow on road and sidewalks, wheel tracks in the lanes; bright overcast light.
conditions:
  snow: 0.9
  exposure: 1.05
  sun_elevation_deg: 25
  noise_sigma: 3.0
  jpeg_quality: 85
