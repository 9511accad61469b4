# Ablation step "+Reranking": the cosine distance of "+Re-ID" replaced by the
# k-reciprocal re-ranking distance.
inherit: reid
appearance:
  metric: {default: reranking}
