"""`croptrack demo`, shortened: every output exists and holds both presets."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.eval import METRIC_KEYS


def test_demo_writes_video_metrics_counts_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(
        app, ["demo", "--out", str(out), "--frames", "20", "--embedder", "hsv"]
    )
    assert result.exit_code == 0, result.output
    assert "bytetrack" in result.output and "croptrack" in result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics) == ["bytetrack", "croptrack", "default", "default counted"]
    speed = {"tracker_ms", "pipeline_fps"}
    assert set(metrics["croptrack"]) >= {*METRIC_KEYS, "true", "predicted", "CountErr", *speed}
    for preset in metrics.values():  # like with like: every preset timed the same two ways
        assert preset["tracker_ms"] > 0 and preset["pipeline_fps"] > 0
        # a frame's update takes less than the whole frame (decoding, embedding, writing)
        assert preset["tracker_ms"] < 1000 / preset["pipeline_fps"]
    assert "tracker ms/frame" in result.output and "pipeline frames/s" in result.output
    cap = cv2.VideoCapture(str(out / "cotton-demo-default.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 20
    rows = list(csv.DictReader((out / "counts.csv").open()))
    assert [r["preset"] for r in rows] == ["bytetrack", "croptrack", "default", "default counted"]
    assert int(rows[1]["objects"]) == metrics["croptrack"]["predicted"]
    # the counting stage's row: every id of its file is one object (min_track_length 1)
    counted = np.loadtxt(out / "default" / "cotton-demo.counted.txt", delimiter=",", ndmin=2)
    assert (
        int(rows[3]["objects"]) == len(np.unique(counted[:, 1]))
        and rows[3]["min_track_length"] == "1"
    )
    stage = metrics["default counted"]
    assert stage["predicted"] - stage["true"] == stage["double"] + stage["false"] - stage["missed"]
    assert (out / "metrics.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for preset in ("bytetrack", "croptrack"):
        assert (out / preset / "cotton-demo.txt").is_file()
