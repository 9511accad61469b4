# Ablation step "+Greedy": the first IoU association replaced by the one-to-many candidate
# generation with greedy appearance-based conflict resolution (plain Kalman filter still).
inherit: reranking
first_association: {default: greedy}
fuse_score_first: {default: false}
