"""Counting objects over a whole sequence: one count per object, not per track."""

from croptrack.counting.config import CountingConfig
from croptrack.counting.counter import ObjectCounter
from croptrack.counting.linking import link_tracklets
from croptrack.counting.stitch import count_objects
from croptrack.counting.tables import ClassCounter, SequenceCounts, count_rows, write_counts
from croptrack.counting.zones import LineZone, PolygonZone, ZoneSpec, run_zones

__all__ = [
    "ClassCounter",
    "CountingConfig",
    "LineZone",
    "ObjectCounter",
    "PolygonZone",
    "SequenceCounts",
    "ZoneSpec",
    "count_objects",
    "count_rows",
    "link_tracklets",
    "run_zones",
    "write_counts",
]
