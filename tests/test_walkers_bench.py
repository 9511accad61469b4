"""The walkers' benchmark script's 60 fps herd: the truth a camera at twice the rate sees."""

import importlib.util
from pathlib import Path

import numpy as np

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "walkers.py"
_SPEC = importlib.util.spec_from_file_location("walkers_bench", _PATH)
walkers = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(walkers)


def test_double_rate_puts_a_box_halfway_between_consecutive_frames() -> None:
    gt = np.array(
        [
            [1, 7, 0.0, 10.0, 20.0, 40.0, 1, 1, 1],
            [2, 7, 10.0, 14.0, 22.0, 40.0, 1, 1, 1],
            [4, 7, 30.0, 14.0, 22.0, 40.0, 1, 1, 1],  # frame 3 missing: nothing drawn over it
            [2, 9, 100.0, 50.0, 30.0, 60.0, 1, 1, 1],
        ]
    )
    out = walkers.double_rate(gt)
    # frame f -> 2f - 1; one halfway box between frames 1 and 2 of id 7 (at 2), none elsewhere
    assert out[:, :2].tolist() == [[1, 7], [2, 7], [3, 7], [3, 9], [7, 7]]
    assert out[1, 2:6].tolist() == [5.0, 12.0, 21.0, 40.0]
    assert out[2, 2:6].tolist() == [10.0, 14.0, 22.0, 40.0]
    assert out[4, 2:6].tolist() == [30.0, 14.0, 22.0, 40.0]
