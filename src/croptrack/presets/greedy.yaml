# Ablation step "+Greedy": the first IoU association replaced by the one-to-many candidate
# generation with greedy appearance-based conflict resolution (plain Kalman filter still).
inherit: reranking
first:
  association: {default: greedy}
  fuse_score: {default: false}
