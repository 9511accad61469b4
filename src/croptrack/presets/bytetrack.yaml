# ByteTrack (Zhang et al. 2022), the bottom of the ablation ladder: motion only, IoU
# Hungarian first association (score-fused, as ByteTrack does), low-score second association,
# the plain Kalman filter.
inherit: croptrack
first:
  association: {default: iou}
  fuse_score: {default: true}
appearance:
  metric: {default: none}
motion:
  nsa: {default: "off"}
