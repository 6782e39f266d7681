%YAML:1.0
matcher:
  max_corners: 400 # comment
search:
  grid_step_m: 8
  grid_step_deg: 0
