"""Names the metrics, the counts and the CLI share, importable without TrackEval or SciPy
(`croptrack --help` shows them and must stay fast)."""

from croptrack.names import METRIC_KEYS as METRIC_KEYS

COMBINED = "COMBINED"
COUNTED = ".counted.txt"  # the counting stage's file, <name>.counted.txt beside <name>.txt
