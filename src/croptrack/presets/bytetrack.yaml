# ByteTrack (Zhang et al. 2022), the bottom of the ablation ladder: motion only, IoU
# Hungarian first association (score-fused, as ByteTrack does), low-score second association,
# the plain Kalman filter.
inherit: croptrack
first_association: {default: iou}
fuse_score_first: {default: true}
appearance_metric: {default: none}
nsa: {default: "off"}
