%YAML:1.0
# SafeDrive's own settings (the built-in defaults): tuned for speed and accuracy. config/paper.yaml is the
# paper's method for comparison. Sections left out keep the defaults of the stage options structs.
camera:
  hfov_deg: 60.0
