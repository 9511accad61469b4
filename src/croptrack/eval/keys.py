"""Names the metrics, the counts and the CLI share, importable without TrackEval or SciPy
(`croptrack --help` shows them and must stay fast)."""

METRIC_KEYS = ("HOTA", "DetA", "AssA", "MOTA", "IDF1", "IDP", "IDR", "IDsw", "Frag")
COMBINED = "COMBINED"
