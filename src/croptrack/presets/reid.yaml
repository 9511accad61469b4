# Ablation step "+Re-ID": ByteTrack plus a cosine appearance association of the tracks and
# detections left unmatched by the first (IoU) association.
inherit: bytetrack
appearance:
  metric: {default: cosine}
