# CropTrack as the authors' public code runs it (spec page, "where the public code departs"):
# NSA never receives the confidence, distances gated at 600 px first and 300 px second,
# looser/tighter thresholds, scores fused into the second association, a bank of P copies
# of the first feature with no re-normalisation and low-score updates, Zhong's k1/k2 of
# the code (15, 5), the Kalman-filtered box written out, and no appearance guard.
inherit: croptrack
first:
  iou_thresh: {default: 0.875}
appearance:
  distinct_prototypes: {default: false}
  renormalise_prototypes: {default: false}
  update_bank_on_low: {default: true}
  k1: {default: 15}
  k2: {default: 5}
  gate: {default: 2.0}
second:
  delta: {default: 300.0}
  thresh: {default: 0.5}
  fuse_score: {default: true}
  gate: {default: none}
low:
  thresh: {default: 0.6}
unconfirmed:
  thresh: {default: 0.6}
lifecycle:
  new_track_thresh: {default: 0.7}
motion:
  output_box: {default: kalman}
  nsa: {default: "off"}
