%YAML:1.0
matcher:
  max_cornerz: 400
