%YAML:1.0
---
camera: {hfov_deg: 70}
