"""Fuzz test of every reader of user input (issue 11): seeded, malformed variants of valid
det/gt/results/seqinfo/features/YAML files, sequence and evaluation folders, and `--set` items.

Each call must return a value that keeps the reader's promises, or raise a CropTrackError naming
the file in one short line, within a time and memory bound far above what a tiny file needs:
the bounds catch hangs and work that grows with a number or an alias in the file, not slowness.
The generator is seeded (SEED), so a failure names an input that reproduces.
"""

from __future__ import annotations

import faulthandler
import gc
import io
import random
import struct
import sys
import time
import tracemalloc
import types
import warnings
from collections.abc import Callable, Iterable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import numpy as np
import pytest

from croptrack import config as config_module
from croptrack.config import TrackerConfig, parse_overrides
from croptrack.errors import CropTrackError
from croptrack.eval import COMBINED, METRIC_KEYS, evaluate
from croptrack.io import mot

SEED = 11
TIME_LIMIT_S = 5.0  # per call: a tiny file takes milliseconds, 4x more under tracemalloc
HANG_S = 60.0  # a call still running then is a hang: stop the run, printing where it hung
MEMORY_LIMIT_MB = 200.0  # traced peak per call
MESSAGE_LIMIT = 300  # characters of an error message, not counting the paths in it
MB = 2**20
pytestmark = pytest.mark.filterwarnings("error")  # a warning printed beside the error is noise

DET = "".join(
    f"{f},-1,{10 + 30 * k + f},{20 + k},20,{25 + k},0.{9 - k},-1,-1,-1\n"
    for f in (1, 2, 3)
    for k in range(3)
)
GT = "".join(
    f"{f},{k + 1},{10 + 30 * k + f},{20 + k},20,{25 + k},1,1,1\n" for f in (1, 2, 3) for k in (0, 1)
)
RESULTS = "".join(
    f"{f},{k + 1},{11 + 30 * k + f},{20 + k},20,{25 + k},0.8,-1,-1,-1\n"
    for f in (1, 2, 3)
    for k in (0, 1)
)
SEQINFO = (
    "[Sequence]\nname=s\nimDir=img1\nframeRate=30\nseqLength=5\nimWidth=640\nimHeight=480\n"
    "imExt=.jpg\n"
)
YAML = (
    "# a user's configuration\ntrack_high_thresh: 0.6\nk1: 20\nk2: 6\n"
    "alphas: [0.1, 0.5]\nnsa: paper\ncamera_motion: none\nclass_aware: false\n"
    "track_buffer: {default: 30, type: randint, range: [10, 90]}\n"
)
N_FEATURE_ROWS = 4

# Field values that are each wrong somewhere: not numbers, not finite, out of every range, too
# precise or too long for float64, digits numpy or Python read differently, control characters.
TOKENS = (
    "", " ", "x", "nan", "-nan", "inf", "-inf", "1e300", "-1e300", "1e309", "1000000000000",
    "1000000000", "-5", "0", "-0", "0.5", "1e-320", "0x10", "1_000", "+", "-", ".", "1e", "1.5.2",
    "9007199254740993", "1" * 400, "\u0661\u0662", "\u00bd", "\u00a01", "1.0000000000000001",
    "True", "None", "'1'", '"1"', "1;2", "1 2", "\t1", "\x00", "\x7f", "\u202e1", "[1]", "{}",
    "%(x)s", "=", ":", "&a", "*a", "!!binary AAAA", "- 1",
)  # fmt: skip
LONG_TOKENS = ("1" * 400, "x" * 300, "-" + "9" * 200, "0." + "1" * 300, "a,b=c:" * 60)
JUNK_LINES = ("", "   ", "# comment", ",,,", "1", "\t", "\x0c", "[Sequence]", "key", "==", "\r")


# --------------------------------------------------------------------------- the mutator


LineOp = Callable[[random.Random, list[str]], None]  # edits a file's lines in place


def _field_op(sep: str) -> LineOp:
    """Change one field of one line (split at `sep`): replace, drop, add or blank it."""

    def op(rng: random.Random, lines: list[str]) -> None:
        if not lines:
            return
        i = rng.randrange(len(lines))
        fields = lines[i].split(sep)
        j = rng.randrange(len(fields))
        action = rng.choice(("replace", "replace", "drop", "add"))
        if action == "replace":
            fields[j] = rng.choice(TOKENS)
        elif action == "drop":
            del fields[j]
        else:
            fields.insert(j, rng.choice(TOKENS))
        lines[i] = sep.join(fields)

    return op


def _line_op(rng: random.Random, lines: list[str]) -> None:
    """Duplicate, drop, swap, cut or insert a line."""
    action = rng.choice(("dup", "drop", "swap", "cut", "insert", "insert"))
    i = rng.randrange(len(lines)) if lines else 0
    if action == "insert" or not lines:
        lines.insert(i, rng.choice(JUNK_LINES + TOKENS))
    elif action == "dup":
        lines.insert(i, lines[i])
    elif action == "drop":
        del lines[i]
    elif action == "swap":
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]


def _size_op(rng: random.Random, lines: list[str]) -> None:
    """A very long line or field, or the file's lines many times over: a few kilobytes, or past
    the 64 KiB a configuration may have (PyYAML takes ~1 s per 50 KiB under tracemalloc)."""
    action = rng.choice(("long_line", "long_field", "many_lines", "many_fields"))
    i = rng.randrange(len(lines)) if lines else 0
    if action == "long_line":
        lines.insert(i, rng.choice("1,x=: ") * rng.choice((2_000, 5_000, 70_000, 200_000)))
    elif action == "long_field":
        lines.insert(i, "9" * rng.choice((400, 5_000, 70_000)))
    elif action == "many_lines":
        lines[:] = lines * rng.choice((20, 100, 2_000))
    else:
        lines.insert(i, ",".join(["1"] * rng.choice((100, 1_000, 40_000))))


def _byte_op(rng: random.Random, data: bytes) -> bytes:
    """BOMs, NULs, invalid UTF-8, truncation, garbage, another encoding, other line ends."""
    at = rng.randrange(len(data) + 1)
    action = rng.choice(
        ("bom", "bom_inside", "nul", "bad_utf8", "truncate", "garbage", "utf16", "crlf", "cr")
    )
    if action == "bom":
        return b"\xef\xbb\xbf" + data
    if action == "bom_inside":
        return data[:at] + b"\xef\xbb\xbf" + data[at:]
    if action == "nul":
        return data[:at] + b"\x00" * rng.randrange(1, 4) + data[at:]
    if action == "bad_utf8":
        bad = rng.choice((b"\xff", b"\xe9", b"\xc3", b"\xed\xa0\x80", b"\x80"))
        return data[:at] + bad + data[at:]
    if action == "truncate":
        return data[:at]
    if action == "garbage":
        return data[:at] + rng.randbytes(rng.randrange(1, 64)) + data[at:]
    if action == "utf16":
        return data.decode("utf-8", "replace").encode("utf-16")
    if action == "crlf":
        return data.replace(b"\n", b"\r\n")
    return data.replace(b"\n", b"\r")


def _whole_file(rng: random.Random) -> bytes:
    """A file that is nothing like the format."""
    return rng.choice((
        b"", b"\n\n\n", b" \t \r\n", b"\xef\xbb\xbf", rng.randbytes(rng.randrange(1, 4096)),
        b"\x00" * 1000, b"\n" * 50_000, b"\x89PNG\r\n\x1a\n" + rng.randbytes(100),
    ))  # fmt: skip


def _mutants(
    valid: str, n: int, seed: int, sep: str, extra: tuple[LineOp, ...] = ()
) -> Iterator[tuple[int, bytes]]:
    """`n` (case number, bytes) variants of the `valid` text: 1-3 edits each, line or field
    edits (fields split at `sep`) and `extra` edits before encoding, byte edits after."""
    rng = random.Random(seed)
    text_ops: list[LineOp] = [_field_op(sep)] * 4 + [_line_op] * 3 + [_size_op] + list(extra)
    for case in range(n):
        if rng.random() < 0.05:
            yield case, _whole_file(rng)
            continue
        lines = valid.split("\n")
        data = None
        for _ in range(rng.randint(1, 3)):
            if rng.random() < 0.75:
                if data is not None:  # a byte edit came first: go on from its bytes
                    lines = data.decode("utf-8", "replace").split("\n")
                    data = None
                rng.choice(text_ops)(rng, lines)
            else:
                data = _byte_op(rng, data if data is not None else "\n".join(lines).encode())
        yield case, data if data is not None else "\n".join(lines).encode("utf-8", "surrogatepass")


# --------------------------------------------------------------------------- checks


_HANG_FILE: Any = sys.__stderr__  # where the watchdog in _call writes; see hang_report


@pytest.fixture(autouse=True)
def hang_report(pytestconfig: pytest.Config) -> Iterator[None]:
    """Where the watchdog writes: pytest captures stderr and loses it at exit, so use the copy
    of the terminal's stderr that pytest's faulthandler plugin keeps (if there is one)."""
    global _HANG_FILE
    try:
        from _pytest.faulthandler import fault_handler_stderr_fd_key

        _HANG_FILE = pytestconfig.stash.get(fault_handler_stderr_fd_key, sys.__stderr__)
    except ImportError:
        _HANG_FILE = sys.__stderr__
    yield


@pytest.fixture
def traced() -> Iterator[None]:
    """Trace allocations (numpy's too) for the whole test; each call reads its own peak.
    Tracing makes PyYAML about 4x slower, so tests of fixed, known inputs go without."""
    tracemalloc.start()
    yield
    tracemalloc.stop()


def _call(label: str, call: Callable[..., Any], *args: Any) -> Any:
    """What `call(*args)` returns or the CropTrackError it raises, within the time and memory
    bounds; any other exception fails the test, naming the input."""
    tracemalloc.reset_peak()  # (0, 0) from here on when not tracing
    before = tracemalloc.get_traced_memory()[0]
    # a watchdog thread: a hang (in C code too, where no signal handler runs) ends the test run
    # with every thread's traceback instead of blocking CI
    faulthandler.dump_traceback_later(HANG_S, exit=True, file=_HANG_FILE)
    start = time.perf_counter()
    try:
        out = call(*args)
    except CropTrackError as exc:
        out = exc
    except Exception as exc:
        raise AssertionError(f"{label}: {type(exc).__name__} escaped: {str(exc)[:300]}") from exc
    finally:
        faulthandler.cancel_dump_traceback_later()
    seconds = time.perf_counter() - start
    peak = (tracemalloc.get_traced_memory()[1] - before) / MB
    assert seconds < TIME_LIMIT_S, f"{label}: took {seconds:.1f} s"
    assert peak < MEMORY_LIMIT_MB, f"{label}: peak {peak:.0f} MB"
    return out


def _check_message(label: str, exc: CropTrackError, names: str, root: Path | None) -> None:
    """One line naming `names` (a file's path, or a word for inputs that are not files), short
    once the paths under `root` are taken out."""
    text = str(exc)
    assert names in text, f"{label}: message does not name {names}: {text[:300]}"
    assert "\n" not in text and "\r" not in text, f"{label}: message spans lines: {text[:300]!r}"
    rest = text.replace(str(root), "") if root is not None else text
    assert len(rest) <= MESSAGE_LIMIT, f"{label}: message of {len(rest)} characters: {rest[:200]}"


def _fuzz_file(
    path: Path,
    mutants: Iterable[tuple[int, bytes]],
    name: str,
    check: Callable[[str, Any], None],
    reader: Callable[..., Any],
    *args: Any,
) -> None:
    """Write each mutant to `path` and read it with `reader(path, *args)`: a refusal must name
    `path` in one short line, a value must pass `check(label, value)`, and both must occur."""
    outcomes = {"read": 0, "refused": 0}
    for case, data in mutants:
        path.write_bytes(data)
        label = f"{name} case {case}"
        out = _call(label, reader, path, *args)
        if isinstance(out, CropTrackError):
            _check_message(label, out, str(path), path.parent)
            outcomes["refused"] += 1
        else:
            check(label, out)
            outcomes["read"] += 1
    assert min(outcomes.values()) >= 10, outcomes  # the mutants reach both outcomes


def _check_rows(label: str, rows: np.ndarray, width: int, unique_ids: bool) -> None:
    """What every table reader promises: (N, width) float64, finite, integer frames >= 1 and
    ids, positive sizes, and (gt, results) one row per id and frame."""
    assert rows.dtype == np.float64 and rows.ndim == 2 and rows.shape[1] == width, label
    assert np.isfinite(rows).all(), label
    frames, ids = rows[:, 0], rows[:, 1]
    assert (frames >= 1).all() and (frames <= mot.MAX_FRAMES).all(), label
    assert (frames == np.round(frames)).all() and (ids == np.round(ids)).all(), label
    assert (rows[:, 4] > 0).all() and (rows[:, 5] > 0).all(), label
    assert not unique_ids or mot.find_duplicate_ids(frames, ids) is None, label


def _check_seqinfo(label: str, info: mot.SeqInfo) -> None:
    assert info.name.strip() and "/" not in info.name, label
    assert np.isfinite(info.frame_rate) and info.frame_rate > 0, label
    assert 1 <= info.seq_length <= mot.MAX_FRAMES, label
    assert 1 <= info.width <= mot.MAX_SIDE and 1 <= info.height <= mot.MAX_SIDE, label
    assert ".." not in Path(info.im_dir).parts and not Path(info.im_dir).is_absolute(), label


# --------------------------------------------------------------------------- MOT tables


@pytest.mark.usefixtures("traced")
@pytest.mark.parametrize(
    ("reader", "valid", "width", "unique_ids"),
    [
        (mot.read_det, DET, 10, False),
        (mot.read_gt, GT, 9, True),
        (mot.read_results, RESULTS, 10, True),
    ],
    ids=["det", "gt", "results"],
)
def test_table_readers(tmp_path: Path, reader, valid: str, width: int, unique_ids: bool) -> None:
    def check(label: str, rows: np.ndarray) -> None:
        _check_rows(label, rows, width, unique_ids)

    mutants = _mutants(valid, 250, SEED, ",")
    _fuzz_file(tmp_path / "table.txt", mutants, reader.__name__, check, reader)


# --------------------------------------------------------------------------- seqinfo.ini


INI_LINES = (
    "[Sequence]", "[sequence]", "[Sequence", "[]", "[Other]", "  continued", "\tname=t", "name",
    "=5", "seqLength: 7", "SEQLENGTH=6", "n\u00e4me=x", "name=..", "name=a/b", "imDir=../../..",
    "imDir=/etc", "; note", "[DEFAULT]", "imWidth=0", "imHeight=99999", "frameRate=nan",
)  # fmt: skip


INI_KEYS = ("name", "imDir", "frameRate", "seqLength", "imWidth", "imHeight", "imExt")


def _ini_op(rng: random.Random, lines: list[str]) -> None:
    """A key set to a token, or a line inserted: section headers, continuation lines, keys
    without values, odd or repeated keys."""
    if rng.random() < 0.5:
        key = rng.choice(INI_KEYS)
        at = [i for i, line in enumerate(lines) if line.startswith(f"{key}=")]
        value = f"{key}={rng.choice(LONG_TOKENS if rng.random() < 0.3 else TOKENS)}"
        if at:
            lines[at[0]] = value
        else:
            lines.append(value)
    else:
        lines.insert(rng.randrange(len(lines) + 1), rng.choice(INI_LINES))


@pytest.mark.usefixtures("traced")
def test_seqinfo_reader(tmp_path: Path) -> None:
    mutants = _mutants(SEQINFO, 250, SEED + 1, "=", extra=(_ini_op,) * 3)
    _fuzz_file(tmp_path / "seqinfo.ini", mutants, "read_seqinfo", _check_seqinfo, mot.read_seqinfo)


# --------------------------------------------------------------------------- folders


def _sequence_folder(root: Path) -> dict[str, Path]:
    """A valid sequence folder (seqinfo, det, gt) and a results folder for it."""
    files = {
        "seqinfo": root / "gt" / "s" / "seqinfo.ini",
        "det": root / "gt" / "s" / "det" / "det.txt",
        "gt": root / "gt" / "s" / "gt" / "gt.txt",
        "results": root / "results" / "s.txt",
    }
    for key, text in (("seqinfo", SEQINFO), ("det", DET), ("gt", GT), ("results", RESULTS)):
        files[key].parent.mkdir(parents=True, exist_ok=True)
        files[key].write_text(text)
    return files


VALID = {"seqinfo": SEQINFO, "det": DET, "gt": GT, "results": RESULTS}
SEPARATORS = {"seqinfo": "=", "det": ",", "gt": ",", "results": ","}


def _folder_cases(keys: tuple[str, ...], n: int, seed: int) -> Iterator[tuple[str, int, bytes]]:
    """(file mutated, case, its bytes): `n` cases, each one file of `keys` mutated."""
    streams = {k: _mutants(VALID[k], n, seed + i, SEPARATORS[k]) for i, k in enumerate(keys)}
    for case in range(n):
        key = keys[case % len(keys)]
        yield key, case, next(streams[key])[1]


@pytest.mark.usefixtures("traced")
def test_load_sequence(tmp_path: Path) -> None:
    files = _sequence_folder(tmp_path)
    seq = files["gt"].parent.parent
    for key, case, data in _folder_cases(("seqinfo", "det", "gt"), 60, SEED + 2):
        files[key].write_bytes(data)
        label = f"load_sequence case {case} ({key})"
        out = _call(label, mot.load_sequence, seq)
        if isinstance(out, CropTrackError):
            _check_message(label, out, str(files[key]), tmp_path)
        else:
            assert isinstance(out, mot.MotSequence) and out.info is not None, label
            _check_seqinfo(label, out.info)
            _check_rows(label, out.det, 10, False)
            _check_rows(label, out.gt, 9, True)
            last = max(out.det[:, 0].max(initial=0), out.gt[:, 0].max(initial=0))
            assert last <= out.info.seq_length, label
        files[key].write_text(VALID[key])


@pytest.mark.usefixtures("traced")
def test_evaluate(tmp_path: Path) -> None:
    files = _sequence_folder(tmp_path)
    scored = 0
    for key, case, data in _folder_cases(("seqinfo", "gt", "results"), 60, SEED + 3):
        files[key].write_bytes(data)
        label = f"evaluate case {case} ({key})"
        out = _call(label, evaluate, tmp_path / "gt", tmp_path / "results")
        if isinstance(out, CropTrackError):
            _check_message(label, out, str(files[key]), tmp_path)
        else:
            assert set(out) == {"s", COMBINED} and set(METRIC_KEYS) <= set(out["s"]), label
            scored += 1
        files[key].write_text(VALID[key])
    assert scored >= 5  # some mutants still score


# --------------------------------------------------------------------------- features .npy


def _npy(header: str, body: bytes, version: bytes = b"\x01\x00") -> bytes:
    """An .npy file with this header dict text (padded as numpy pads it) and body."""
    text = header.encode("latin1") + b" "
    text += b" " * (-(len(text) + 11) % 64) + b"\n"
    size = struct.pack("<H", len(text)) if version[0] == 1 else struct.pack("<I", len(text))
    return b"\x93NUMPY" + version + size + text + body


DESCRS = ("<c8", "|O", "<U4", "|b1", "<m8[s]", "<M8[D]", "|V4", ">f8", "<f2", "<i8", "|u1",
          "[('a', '<f4')]", "garbage", "<f4'", "<f16")  # fmt: skip
SHAPES = ("(4,)", "(4, 8, 1)", "()", "(1000000000000, 8)", "(4, 1000000000000)", "(-1, 8)",
          "(0, 8)", "(4, 0)", "(3, 8)", "(5, 8)", "(4, 9223372036854775807)", "x",
          "(4, 8")  # fmt: skip


def _feature_mutant(rng: random.Random) -> bytes:
    """A malformed or surprising features file: a header field, the values, the version or
    bytes changed, an .npz archive or a pickled object array; then maybe cut or extended."""
    descr, shape, order, version = "'<f4'", f"({N_FEATURE_ROWS}, 8)", "False", b"\x01\x00"
    body = np.random.default_rng(rng.randrange(1000)).random((N_FEATURE_ROWS, 8), np.float32)
    action = rng.choice(("descr", "shape", "order", "values", "version", "bytes", "npz", "pickle"))
    if action == "descr":
        descr = rng.choice(DESCRS)
        descr = descr if descr.startswith("[") else repr(descr)
    elif action == "shape":
        shape = rng.choice(SHAPES)
    elif action == "order":
        order = rng.choice(("True", "1", "'no'"))
    elif action == "values":
        body[rng.randrange(N_FEATURE_ROWS), rng.randrange(8)] = rng.choice(
            (np.nan, np.inf, -np.inf)
        )
    elif action == "version":
        version = rng.choice((b"\x02\x00", b"\x03\x00", b"\x09\x00", b"\x00\x00"))
    header = f"{{'descr': {descr}, 'fortran_order': {order}, 'shape': {shape}, }}"
    data = _npy(header, body.tobytes(), version)
    if action in ("npz", "pickle"):  # a pickled object array must not be loaded
        buffer = io.BytesIO()
        if action == "npz":
            np.savez(buffer, body)
        else:
            np.save(buffer, np.array([{"a": 1}] * N_FEATURE_ROWS, dtype=object), allow_pickle=True)
        data = buffer.getvalue()
    if action == "bytes":
        data = _byte_op(rng, data)
    if rng.random() < 0.3:
        cut = rng.randrange(len(data) + 1)
        data = data[:cut] if rng.random() < 0.5 else data + rng.randbytes(rng.randrange(1, 64))
    return data


@pytest.mark.usefixtures("traced")
def test_read_features(tmp_path: Path) -> None:
    rng = random.Random(SEED + 4)
    mutants = (
        (case, _whole_file(rng) if rng.random() < 0.05 else _feature_mutant(rng))
        for case in range(200)
    )

    def check(label: str, out: np.ndarray) -> None:
        assert out.dtype == np.float32 and out.shape[0] == N_FEATURE_ROWS, label
        assert out.ndim == 2 and np.isfinite(out).all(), label

    path, det = tmp_path / "det.npy", tmp_path / "det.txt"
    _fuzz_file(path, mutants, "read_features", check, mot.read_features, N_FEATURE_ROWS, det)


def test_npz_archives_whole_or_cut_are_refused_and_closed(tmp_path: Path) -> None:
    """Before: a cut .npz raised zipfile.BadZipFile from np.load, which also left the file
    open (a ResourceWarning at garbage collection)."""
    path = tmp_path / "det.npy"
    buffer = io.BytesIO()
    np.savez(buffer, np.zeros((N_FEATURE_ROWS, 8)))
    for data in (buffer.getvalue(), buffer.getvalue()[:-30], buffer.getvalue()[:40]):
        path.write_bytes(data)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with pytest.raises(CropTrackError, match=r"det\.npy: expected one \.npy array, found"):
                mot.read_features(path, N_FEATURE_ROWS)
            gc.collect()
        assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


# --------------------------------------------------------------------------- YAML


def _bomb(levels: int = 10) -> str:
    """Billion laughs: `levels` anchors, each a list of nine aliases of the one before, in one
    flow sequence (9^levels leaves if expanded)."""
    parts = ["&l0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    parts += [f"&l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return f"[{', '.join(parts)}]"


def _nested(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


# Values that are wrong for some field: types, tags, bombs, depth, sizes, dates.
YAML_VALUES = (
    "~", "true", "no", "'text'", "''", "[1, 2]", "[]", "{a: 1}", "{default: x}", "{}", ".nan",
    ".inf", "-.inf", "1e300", "-1e300", "1000000000000", "-1", "0", "3.5", "20.0", "0x_",
    "2001-13-45", "2001-12-14", "12:30:00", "!!binary AAAA", "!!set {a: ~}", "!!bool maybe",
    "!!int x", "!!float x", "!!timestamp x", "!!map [1]", "!!omap [{a: 1}]", "!!str [1]",
    "!!python/object/apply:os.system ['touch CANARY']", "!custom 1", "&a [*a]", "*undefined",
    _bomb(), f"{{default: {_bomb()}}}", _nested(3000), "1" + "0" * 5000, "0x" + "f" * 5000,
    "'" + "x" * 10_000 + "'", '"\\x00"', '"\\ud800"', "[0.5] * 3", "[0.1, 0.5, 0.9, 1.0]",
    "[0.1, '0.5']", "[true]", "{0.2: a}", "{default: 3, rnage: 1}",
    "{default: 3, range: " + _bomb() + "}",
)  # fmt: skip
YAML_LINES = (
    "1: 2", "~: 2", "[a]: 1", "? {a: 1}\n: 1", "<<: {k1: 3}", "<<: *undefined", "---", "...",
    "%YAML 1.1", "%TAG ! tag:example.com,2000:", "k1: 20", "k1 : 12", "  k2: 4", "\tk1: 3",
    "unknown_key: 1", "preset: bytetrack", "preset: nope", "preset: " + _bomb(), "inherit: reid",
    "- 1", "k1", ":", "'k1': 3", '"k\\x001": 3', "k1: [1,", "{", "&x k1: 3", "*x: 3",
    _bomb() + ": 1", "q: " + _bomb(), "---\nk1: 3",
)  # fmt: skip


def _yaml_op(rng: random.Random, lines: list[str]) -> None:
    """Set a key to a wrong value, or insert a line of YAML structure."""
    i = rng.randrange(len(lines) + 1)
    if rng.random() < 0.6:
        key = rng.choice([*config_module._TYPES, "preset"])
        lines.insert(i, f"{key}: {rng.choice(YAML_VALUES + TOKENS)}")
    else:
        lines.insert(i, rng.choice(YAML_LINES))


def _check_config(label: str, cfg: TrackerConfig) -> None:
    """A loaded configuration holds its annotated types and survives a round trip."""
    assert isinstance(cfg, TrackerConfig), label
    assert TrackerConfig(**cfg.to_dict()) == cfg, label
    assert isinstance(cfg.k1, int) and isinstance(cfg.alphas, tuple), label


@pytest.mark.usefixtures("traced")
def test_yaml_config_files(tmp_path: Path) -> None:
    canary = tmp_path / "CANARY"
    mutants = (
        (case, data.replace(b"CANARY", str(canary).encode()))
        for case, data in _mutants(YAML, 160, SEED + 5, ": ", extra=(_yaml_op,) * 16)
    )
    _fuzz_file(tmp_path / "mine.yaml", mutants, "from_yaml", _check_config, TrackerConfig.load)
    assert not canary.exists()


def _wrong_values(kind: Any) -> list[str]:
    """YAML values of the wrong type (or out of every range) for a field annotated `kind`."""
    common = ["~", "[1, 2]", "{a: 1}", ".nan", "2001-12-14", _bomb(), "&a [*a]"]
    if get_origin(kind) in (Union, types.UnionType):  # optional: null (off) is a right value
        (kind,) = (a for a in get_args(kind) if a is not type(None))
        return [v for v in _wrong_values(kind) if v != "~"]
    if kind is bool:
        return [*common, "1", "0", "'true'", "0.5"]
    if kind is int:
        return [*common, "3.5", "true", "'3'", "-1.0e+300", "1" + "0" * 5000, ".inf"]
    if kind is float:
        return [*common, "true", "'0.5'", "-1.0e+300", "1.0e+400", "[0.5]"]
    if get_origin(kind) is tuple:
        return [
            *common[:1],
            "0.5",
            "'0'",
            "[]",
            "[1.0]",
            "['a']",
            "[0.1, true]",
            "{0.2: a}",
            str([0.1] * 17),
            "[.nan]",
        ]
    return [*common, "1", "true", "bogus", "''", "3.5"]  # strings and choices


TYPES = config_module._TYPES  # top-level fields and SECTION.key
FIELDS = TYPES


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_wrong_types_for_every_field(tmp_path: Path, field: str) -> None:
    """In a file (plain and BoxMOT-style) and in --set, each wrong value is a ConfigError that
    names the field (and file:line), within the bounds."""
    path = tmp_path / "mine.yaml"
    for value in _wrong_values(TYPES[field]):
        for text in (f"k2: 6\n{field}: {value}\n", f"k2: 6\n{field}: {{default: {value}}}\n"):
            path.write_text(text)
            label = f"{field}: {value[:40]}"
            out = _call(label, TrackerConfig.from_yaml, path)
            assert isinstance(out, CropTrackError), f"{label}: accepted as {out}"
            _check_message(label, out, f"{path}:2: ", tmp_path)
            named = field in str(out) or "not valid YAML" in str(out) or "key " in str(out)
            assert named, f"{label}: {out}"
        out = _call(label, parse_overrides, [f"{field}={value}"])
        if get_origin(TYPES[field]) is Literal or TYPES[field] is str:
            assert value not in get_args(TYPES[field]), value
        assert isinstance(out, CropTrackError), f"--set {label}: accepted as {out}"
        _check_message(label, out, "--set ", tmp_path)


@pytest.mark.usefixtures("traced")
def test_alias_bombs_are_bounded(tmp_path: Path) -> None:
    """Aliases share one object, so a bomb costs nothing until something walks it: wherever it
    sits, the reader must refuse it without expanding it (before: repr() of it in the message
    ran past any time limit)."""
    path = tmp_path / "mine.yaml"
    bomb = _bomb(12)  # 9^12 = 2.8e11 leaves
    places = [f"{f}: {bomb}" for f in sorted(FIELDS)]
    places += [f"preset: {bomb}", f"k1: {{default: {bomb}}}", f"extra: {bomb}", f"{bomb}: 1"]
    for text in places:
        path.write_text(text + "\n")
        label = f"bomb in {text[:20]}"
        out = _call(label, TrackerConfig.from_yaml, path)
        assert isinstance(out, CropTrackError), label
        _check_message(label, out, str(path), tmp_path)
    out = _call("--set bomb", parse_overrides, [f"alphas={bomb}"])
    assert isinstance(out, CropTrackError)
    _check_message("--set bomb", out, "--set ", tmp_path)


@pytest.mark.usefixtures("traced")
def test_yaml_with_thousands_of_values_is_refused_early(tmp_path: Path) -> None:
    """PyYAML composes ~20,000 values a second: a long list must not take seconds (before: a
    1 MB file of them was accepted for parsing and took about a minute)."""
    path = tmp_path / "mine.yaml"
    path.write_text("alphas: [" + "0.5, " * 2000 + "]\n")
    out = _call("long list", TrackerConfig.from_yaml, path)
    assert isinstance(out, CropTrackError)
    assert str(out) == f"{path}:1: not valid YAML: more than 1000 values; not a configuration"
    out = _call("--set long list", parse_overrides, ["alphas=[" + "0.5," * 2000 + "]"])
    assert "more than 1000 values" in str(out)


def test_yaml_tags_and_scalars_pyyaml_cannot_convert(tmp_path: Path) -> None:
    """Before: ValueError, KeyError, AttributeError or TypeError from inside PyYAML."""
    path = tmp_path / "mine.yaml"
    for value, problem in [
        ("2001-13-45", "cannot read '2001-13-45' as !!timestamp (month must be in 1..12)"),
        ("!!bool maybe", "cannot read 'maybe' as !!bool"),
        ("!!timestamp x", "cannot read 'x' as !!timestamp"),
        ("0x_", "cannot read '0x_' as !!int"),
        ("1" + "0" * 5000, "as !!int (Exceeds the limit (4300 digits)"),
        ("!!set [1]", "tag '!!set' on a sequence is not allowed in a configuration"),
        ("!!map [1]", "tag '!!map' on a sequence is not allowed in a configuration"),
        ("!!binary AAAA", "tag '!!binary' on a scalar is not allowed"),
    ]:
        path.write_text(f"k2: 6\nk1: {value}\n")
        with pytest.raises(CropTrackError) as exc:
            TrackerConfig.from_yaml(path)
        assert str(exc.value).startswith(f"{path}:2: not valid YAML: "), str(exc.value)
        assert problem in str(exc.value), str(exc.value)


# --------------------------------------------------------------------------- presets


@pytest.fixture
def presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the package's preset files that croptrack.config reads instead."""
    folder = tmp_path / "presets"
    folder.mkdir()
    for name in config_module.PRESETS:
        text = resources.files("croptrack.presets").joinpath(f"{name}.yaml").read_text()
        (folder / f"{name}.yaml").write_text(text)
    monkeypatch.setattr(config_module.resources, "files", lambda package: folder)
    return folder


@pytest.mark.usefixtures("traced")
def test_preset_files(presets: Path) -> None:
    rng = random.Random(SEED + 6)
    names = config_module.PRESETS
    for case in range(48):
        name = names[case % len(names)]
        file = presets / f"{name}.yaml"
        valid = file.read_text()
        data = next(_mutants(valid, 1, rng.randrange(10**6), ": ", extra=(_yaml_op,) * 8))[1]
        file.write_bytes(data)
        label = f"preset {name} case {case}"
        out = _call(label, TrackerConfig.load, name)
        if isinstance(out, CropTrackError):  # a cycle is named by the file that closes it
            named = name if "inherit cycle" in str(out) else f"presets/{name}.yaml"
            _check_message(label, out, named, presets)
        else:
            _check_config(label, out)
        file.write_text(valid)


def test_preset_inherit_cycle_and_bad_parent_name_their_file(presets: Path) -> None:
    croptrack = (presets / "croptrack.yaml").read_text()
    (presets / "croptrack.yaml").write_text("inherit: reid\nk1: {default: 20}\n")
    cycle = r"presets/croptrack\.yaml: inherit cycle reid -> bytetrack -> croptrack -> reid$"
    with pytest.raises(CropTrackError, match=cycle):
        TrackerConfig.preset("reid")  # before: RecursionError reported as "nested too deeply"
    (presets / "croptrack.yaml").write_text(croptrack)
    (presets / "reid.yaml").write_text("inherit: [bytetrack]\n")
    with pytest.raises(CropTrackError, match=r"presets/reid\.yaml: inherit: unknown preset \["):
        TrackerConfig.preset("reid")
    (presets / "reid.yaml").write_text("inherit: bytetrack\nk1: {default: 2.5}\n")
    with pytest.raises(
        CropTrackError, match=r"presets/reid\.yaml:2: appearance\.k1 must be an integer"
    ):
        TrackerConfig.preset("reid")  # before: no file named
    (presets / "reid.yaml").write_bytes(b"inherit: bytetrack\n# caf\xe9\n")
    with pytest.raises(CropTrackError, match=r"presets/reid\.yaml:2: not UTF-8 text"):
        TrackerConfig.preset("reid")  # before: UnicodeDecodeError


# --------------------------------------------------------------------------- --set


GOOD_SETS = (
    "k1=10", "k2 = 3.0", "alphas=[0.2, 0.8]", "nsa=off", "appearance_metric=none",
    "frame_rate=10", "class_aware=true", "camera_motion=none", "delta_first=1000.0",
)  # fmt: skip


@pytest.mark.usefixtures("traced")
def test_set_overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # where `touch CANARY` would land if a tag ran code
    rng = random.Random(SEED + 7)
    keys = [*FIELDS, "preset", "", " k1 ", "K1", "k1\x00", "unknown", "alphas[0]"]
    outcomes = {"read": 0, "refused": 0}
    for case in range(250):
        items = []
        for _ in range(rng.randint(1, 3)):
            if rng.random() < 0.6:
                items.append(rng.choice(GOOD_SETS))
                continue
            key = rng.choice(keys)
            value = rng.choice(YAML_VALUES + TOKENS + ("0.5", "3", "none", "[0.2, 0.8]"))
            sep = rng.choice(("=", "=", "=", "", "==", " = "))
            items.append(f"{key}{sep}{value}")
        label = f"--set case {case}: {[i[:30] for i in items]}"
        out = _call(label, parse_overrides, items)
        if isinstance(out, CropTrackError):
            text = str(out)
            assert text.startswith("--set ") or " must " in text, f"{label}: {text[:200]}"
            _check_message(label, out, "", None)
            outcomes["refused"] += 1
        else:
            _check_config(label, TrackerConfig().replace(**out))
            outcomes["read"] += 1
    assert not (tmp_path / "CANARY").exists()
    assert min(outcomes.values()) >= 10, outcomes
