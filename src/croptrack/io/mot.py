"""MOTChallenge files (seqinfo.ini, det.txt, gt.txt, results) as numpy arrays.

Readers parse the whole text with numpy and only scan line by line when that fails, so that
~100k-line files load in well under a second while bad input still gets `file:line: problem`.
Writers are atomic (`croptrack.files`: temporary file in the same folder, fsync, `os.replace`),
so an interrupted run never leaves a half-written file that a later run would read as valid.
"""

from __future__ import annotations

import configparser
import logging
import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from tokenize import TokenError

import numpy as np

from croptrack.errors import InputError
from croptrack.files import atomic_write_text

log = logging.getLogger(__name__)

__all__ = [
    "SeqInfo",
    "MotSequence",
    "read_seqinfo",
    "read_text",
    "write_seqinfo",
    "read_det",
    "write_det",
    "read_gt",
    "write_gt",
    "read_results",
    "write_results",
    "read_features",
    "load_sequence",
    "check_frames",
    "frames_without_images",
    "blank_frame_size",
    "find_duplicate_ids",
    "tlwh_to_xyxy",
    "xyxy_to_tlwh",
    "mot_rows",
    "clip_boxes",
    "frame_index",
]


# Limits that keep work and memory proportional to a file's rows, not to the numbers in it.
MAX_FRAMES = 10_000_000  # frame numbers and seqLength: 92 hours at 30 fps
MAX_SIDE = 16_384  # pixels: imWidth and imHeight, and frame sizes guessed from boxes
# Pixels: the largest box coordinate or side taken, 61 of the largest frames away. A box may
# stick out of the frame, but not a million pixels; float64 keeps 1e-10 px there, so areas,
# IoU and the Kalman state stay exact (at 1e300 widths vanish into the coordinates' rounding).
MAX_COORD = 1_000_000
EXACT_INT = 2**53  # float64 holds every integer of smaller magnitude exactly, not all larger
# A run without images steps through every frame (empty ones too, so that lost tracks age):
# it may ask for this many frames, plus this many per detection row.
BLANK_FRAMES_FREE, BLANK_FRAMES_PER_ROW = 10_000, 100


def _short(text: str, limit: int = 60) -> str:
    """`text` (a value from a file) cut in the middle to `limit` characters, so that a message
    stays one short line whatever the file holds."""
    return text if len(text) <= limit else f"{text[: limit - 20]}...{text[-17:]}"


# --------------------------------------------------------------------------- seqinfo.ini


@dataclass(frozen=True)
class SeqInfo:
    """The [Sequence] section of a MOTChallenge seqinfo.ini."""

    name: str
    frame_rate: float
    seq_length: int
    width: int
    height: int
    im_dir: str = "img1"
    im_ext: str = ".jpg"


# (ini key, SeqInfo field, type); configparser lower-cases keys, so matching is case-insensitive.
_SEQINFO_KEYS = (
    ("name", "name", str),
    ("frameRate", "frame_rate", float),
    ("seqLength", "seq_length", int),
    ("imWidth", "width", int),
    ("imHeight", "height", int),
)
_SEQINFO_OPTIONAL = (("imDir", "im_dir", "img1"), ("imExt", "im_ext", ".jpg"))


def _seqinfo_file(path: str | Path) -> Path:
    """A seqinfo path may name the file itself or the sequence folder holding it."""
    path = Path(path)
    if path.suffix.lower() == ".ini" and not path.is_dir():
        return path
    return path / "seqinfo.ini"


def _seqinfo_problem(info: SeqInfo) -> tuple[str, str] | None:
    """First (ini key, problem) that makes `info` invalid, or None."""
    if not info.name.strip():
        return "name", "name is empty"
    if any(c in info.name for c in "/\\\0") or info.name.strip() in (".", ".."):
        return "name", f"name={_short(repr(info.name))} is not a plain name (it names output files)"
    if not (np.isfinite(info.frame_rate) and info.frame_rate > 0):
        return "frameRate", f"frameRate must be > 0, got {info.frame_rate:g}"
    if info.seq_length < 1:
        return "seqLength", f"seqLength must be >= 1, got {_short(str(info.seq_length))}"
    if info.seq_length > MAX_FRAMES:
        return (
            "seqLength",
            f"seqLength must be at most {MAX_FRAMES}, got {_short(str(info.seq_length))}",
        )
    for key, value in (("imWidth", info.width), ("imHeight", info.height)):
        if value < 1:
            return key, f"{key} must be > 0, got {_short(str(value))}"
        if value > MAX_SIDE:
            return key, f"{key} must be at most {MAX_SIDE}, got {_short(str(value))}"
    im_dir = Path(info.im_dir)
    if im_dir.is_absolute() or ".." in im_dir.parts:
        return (
            "imDir",
            f"imDir={_short(repr(info.im_dir))} is not a folder inside the sequence folder",
        )
    return None


def _key_line(text: str, key: str) -> int | None:
    """1-based line of `key=` in an ini text (configparser does not keep value line numbers)."""
    pattern = re.compile(rf"^\s*{re.escape(key)}\s*[=:]", re.IGNORECASE)
    for number, line in enumerate(text.splitlines(), start=1):
        if pattern.match(line):
            return number
    return None


def _continuation_line(text: str, key: str, value: str) -> int | None:
    """1-based line of the indented line that configparser joined to `key`'s value."""
    start = _key_line(text, key) or 0
    second = value.split("\n")[1].strip()
    for number, line in enumerate(text.splitlines()[start:], start=start + 1):
        if line[:1].isspace() and line.strip() == second:
            return number
    return start + 1 if start else None


def read_seqinfo(path: str | Path) -> SeqInfo:
    """Read seqinfo.ini (`path` is the file or the sequence folder); InputError if invalid."""
    file = _seqinfo_file(path)
    text = read_text(file, "seqinfo.ini")
    section = _sequence_section(file, text)
    values: dict[str, object] = {}
    for key, field, kind in _SEQINFO_KEYS:
        if key not in section:
            raise InputError(file, f"missing key {key!r} in [Sequence]")
        raw = section[key].strip()
        try:
            values[field] = kind(raw)
        except ValueError:
            expected = "a number" if kind is float else "an integer"  # str() cannot fail
            raise InputError(
                file, f"{key}={_short(repr(raw))} is not {expected}", line=_key_line(text, key)
            ) from None
    for key, field, default in _SEQINFO_OPTIONAL:
        values[field] = section.get(key, default).strip() or default
    info = SeqInfo(**values)  # type: ignore[arg-type]
    problem = _seqinfo_problem(info)
    if problem is not None:
        raise InputError(file, problem[1], line=_key_line(text, problem[0]))
    return info


def _sequence_section(file: Path, text: str) -> configparser.SectionProxy:
    """The [Sequence] section of seqinfo.ini's `text`, every value on one line; InputError
    naming the line of whatever does not parse."""
    parser = configparser.ConfigParser(interpolation=None, empty_lines_in_values=False)
    try:
        parser.read_string(text, source=str(file))
    except configparser.MissingSectionHeaderError as exc:
        raise InputError(file, "no [Sequence] section header", line=exc.lineno) from None
    except configparser.DuplicateOptionError as exc:
        raise InputError(
            file, f"key {_short(repr(exc.option))} appears twice", line=exc.lineno
        ) from None
    except configparser.ParsingError as exc:
        lineno = exc.errors[0][0] if exc.errors else None
        raise InputError(file, "not an ini line (expected key=value)", line=lineno) from None
    except configparser.Error as exc:
        raise InputError(file, f"not a valid ini file ({_short(exc.message, 120)})") from None
    if not parser.has_section("Sequence"):
        raise InputError(file, "missing [Sequence] section")
    section = parser["Sequence"]
    for key, value in section.items():
        if "\n" in value:  # an indented line continues a value: name=a + "  b" is "a\nb"
            raise InputError(
                file,
                f"indented line continues {_short(key)}= (values are one line; unindent it)",
                line=_continuation_line(text, key, value),
            )
    return section


def write_seqinfo(path: str | Path, info: SeqInfo) -> None:
    """Write seqinfo.ini atomically (`path` is the file or the sequence folder)."""
    problem = _seqinfo_problem(info)
    if problem is not None:
        raise ValueError(f"invalid SeqInfo: {problem[1]}")
    text = (
        "[Sequence]\n"
        f"name={info.name}\n"
        f"imDir={info.im_dir}\n"
        f"frameRate={info.frame_rate:.10g}\n"
        f"seqLength={info.seq_length}\n"
        f"imWidth={info.width}\n"
        f"imHeight={info.height}\n"
        f"imExt={info.im_ext}\n"
    )
    atomic_write_text(_seqinfo_file(path), text)


# --------------------------------------------------------------------------- text tables


@dataclass(frozen=True)
class _Layout:
    """How one kind of MOT text table is read: column range and defaults for short lines."""

    kind: str
    columns: str  # for error messages
    min_cols: int
    pad: tuple[float, ...]  # values of the optional trailing columns, up to the full width
    unique_ids: bool  # gt and results may not repeat an id within a frame

    @property
    def max_cols(self) -> int:
        return self.min_cols + len(self.pad)


_DET = _Layout(
    "detection", "frame,id,x,y,w,h,score[,x,y,z]", 7, (-1.0, -1.0, -1.0), unique_ids=False
)
_GT = _Layout(
    "ground truth", "frame,id,x,y,w,h[,conf,class,visibility]", 6, (1.0, 1.0, 1.0), unique_ids=True
)
_RESULTS = _Layout(
    "results", "frame,id,x,y,w,h,score[,-1,-1,-1]", 7, (-1.0, -1.0, -1.0), unique_ids=True
)


def read_text(path: str | Path, what: str) -> str:
    """A user's text file (a UTF-8 byte order mark, as Windows editors write, is dropped); a
    missing file (`what` names its kind) or one that is not UTF-8 is an InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, f"{what} file not found")
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _data_lines(path: Path, what: str) -> tuple[list[str], list[int]]:
    """Non-blank lines with trailing commas/whitespace removed, and their 1-based line numbers."""
    cleaned = [s.rstrip(" \t\r,").lstrip(" \t") for s in read_text(path, what).split("\n")]
    numbers = [i + 1 for i, s in enumerate(cleaned) if s]
    return [cleaned[i - 1] for i in numbers], numbers


def _first_bad_field(path: Path, lines: list[str], numbers: list[int], skip: int = -1) -> None:
    """Slow path: InputError at the first field that is not a number (column `skip` is text)."""
    for line, number in zip(lines, numbers, strict=True):
        for column, field in enumerate(line.split(","), start=1):
            if column - 1 == skip:
                continue
            field = field.strip()
            if not field:
                raise InputError(path, f"column {column} is empty", line=number)
            try:
                float(field)
            except ValueError:
                raise InputError(
                    path, f"column {column} ({_short(repr(field))}) is not a number", line=number
                ) from None


def _parse_numbers(
    path: Path, lines: list[str], numbers: list[int], ncols: np.ndarray, fill: np.ndarray
) -> np.ndarray:
    """Lines -> float64 rows, columns a short line lacks taken from `fill`; InputError if bad.

    numpy parses each group of equal column count in one call; only when that fails are the
    lines scanned one by one, in file order, to name the first bad field.
    """
    out = np.tile(fill, (len(lines), 1))
    try:
        for c in np.unique(ncols):
            sel = ncols == c
            block = lines if sel.all() else [line for line, k in zip(lines, sel, strict=True) if k]
            out[sel, :c] = np.loadtxt(block, delimiter=",", comments=None, ndmin=2)
    except ValueError as exc:
        _first_bad_field(path, lines, numbers)
        # numpy refused a field that Python's float() accepts: pass on numpy's reason
        raise InputError(path, f"cannot parse numbers ({_short(str(exc), 120)})") from None
    return out


# (column, test of a bad value, problem); checked after finiteness, first failing check wins.
_VALUE_CHECKS = (
    (0, lambda v: v != np.round(v), "frame {:g} is not an integer"),
    (0, lambda v: v < 1, "frame {:g} is < 1 (MOTChallenge frames start at 1)"),
    (0, lambda v: v > MAX_FRAMES, f"frame {{:.0f}} is above the limit of {MAX_FRAMES} frames"),
    (1, lambda v: v != np.round(v), "id {:g} is not an integer"),
    (4, lambda v: v <= 0, "width {:g} is not positive"),
    (5, lambda v: v <= 0, "height {:g} is not positive"),
    (2, lambda v: np.abs(v) > MAX_COORD, f"x {{:g}} is beyond +-{MAX_COORD} px"),
    (3, lambda v: np.abs(v) > MAX_COORD, f"y {{:g}} is beyond +-{MAX_COORD} px"),
    (4, lambda v: v > MAX_COORD, f"width {{:g}} is above {MAX_COORD} px"),
    (5, lambda v: v > MAX_COORD, f"height {{:g}} is above {MAX_COORD} px"),
)


def _check_values(
    path: Path, rows: np.ndarray, numbers: list[int], file_cols: tuple[int, ...] | None = None
) -> None:
    """Validate parsed rows: all finite, integer frames >= 1, integer ids, positive w and h,
    coordinates within MAX_COORD.

    `file_cols` gives the file's 1-based column of each row column when they differ.
    """
    finite = np.isfinite(rows)
    if not finite.all():
        row, col = (int(k) for k in np.argwhere(~finite)[0])
        column = file_cols[col] if file_cols is not None else col + 1
        raise InputError(
            path, f"column {column} is {rows[row, col]} (must be finite)", line=numbers[row]
        )
    for col, is_bad, problem in _VALUE_CHECKS:
        bad = is_bad(rows[:, col])
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(path, problem.format(rows[row, col]), line=numbers[row])


def _is_integer(text: str) -> bool:
    try:
        value = Decimal(text)
    except InvalidOperation:
        return False
    return value == value.to_integral_value()


def _check_integers(path: Path, lines: list[str], numbers: list[int], rows: np.ndarray) -> None:
    """Frames and ids (the first two fields) judged on their text, which float64 may round.

    Ids of 2^53 and more would merge (9007199254740993 reads as ...992), and a long field such
    as 1.0000000000000001 would pass as an integer; run after `_check_values`.
    """
    huge = np.abs(rows[:, 1]) >= EXACT_INT
    if huge.any():
        row = int(np.argmax(huge))
        text = lines[row].split(",")[1].strip()
        raise InputError(
            path,
            f"id {_short(text)} is too large (ids must be below 2^53 = {EXACT_INT})",
            numbers[row],
        )
    try:  # plain integers are exact (below 2^53): the common case, in one numpy call
        np.loadtxt(lines, delimiter=",", comments=None, usecols=(0, 1), dtype=np.int64, ndmin=2)
        return
    except ValueError:
        pass
    for line, number in zip(lines, numbers, strict=True):
        for what, text in zip(("frame", "id"), line.split(",", 2)[:2], strict=True):
            text = text.strip()
            # up to 15 characters hold up to 15 significant digits: float64 judged them exactly
            if len(text) > 15 and not _is_integer(text):
                raise InputError(path, f"{what} {_short(text)} is not an integer", line=number)


def find_duplicate_ids(frames: np.ndarray, ids: np.ndarray) -> tuple[int, int] | None:
    """(first row, repeated row) of the earliest repeated (frame, id) pair, or None.

    Ground truth and tracker output must not use one id twice in a frame (TrackEval rejects it).
    """
    if len(frames) < 2:
        return None
    order = np.lexsort((ids, frames))  # stable: equal keys stay in row order
    f, i = frames[order], ids[order]
    dup = (f[1:] == f[:-1]) & (i[1:] == i[:-1])
    if not dup.any():
        return None
    later = order[1:][dup]
    k = int(np.argmin(later))
    return int(order[:-1][dup][k]), int(later[k])


def _read_table(path: str | Path, layout: _Layout) -> np.ndarray:
    """Parse a MOT table -> rows (N, max_cols) float64 in file order."""
    path = Path(path)
    lines, numbers = _data_lines(path, layout.kind)
    if not lines:
        return np.empty((0, layout.max_cols))
    ncols = np.fromiter((s.count(",") for s in lines), np.int64, len(lines)) + 1
    bad = (ncols < layout.min_cols) | (ncols > layout.max_cols)
    if bad.any():
        j = int(np.argmax(bad))
        raise InputError(
            path,
            f"found {ncols[j]} columns, expected {layout.min_cols} to {layout.max_cols} "
            f"({layout.kind}: {layout.columns})",
            line=numbers[j],
        )
    fill = np.concatenate([np.zeros(layout.min_cols), layout.pad])
    out = _parse_numbers(path, lines, numbers, ncols, fill)
    _check_values(path, out, numbers)
    _check_integers(path, lines, numbers, out)
    if layout.unique_ids:
        dup = find_duplicate_ids(out[:, 0], out[:, 1])
        if dup is not None:
            first, again = dup
            raise InputError(
                path,
                f"id {out[again, 1]:g} appears twice in frame {out[again, 0]:g} "
                f"(first at line {numbers[first]})",
                line=numbers[again],
            )
    return out


def read_det(path: str | Path) -> np.ndarray:
    """Detections (N, 10) frame,id,x,y,w,h,score,x,y,z in file order (row i = data line i).

    File order is kept so that row i of a features .npy stays aligned; 7..9-column lines are
    padded with -1.
    """
    return _read_table(path, _DET)


def read_gt(path: str | Path) -> np.ndarray:
    """Ground truth (N, 9) frame,id,x,y,w,h,conf,cls,vis; 6..8-column lines get conf=cls=vis=1."""
    return _read_table(path, _GT)


def read_results(path: str | Path) -> np.ndarray:
    """Tracker output (N, 10) frame,id,x,y,w,h,score,-1,-1,-1 (7..9-column lines padded with -1)."""
    return _read_table(path, _RESULTS)


def _format_rows(rows: np.ndarray, int_cols: tuple[int, ...]) -> str:
    """CSV text: `int_cols` as integers, the other columns with up to 10 significant digits."""
    if len(rows) == 0:
        return ""
    rows = rows.copy()
    rows[:, int_cols] = np.rint(rows[:, int_cols])
    fmt = ",".join("%d" if j in int_cols else "%.10g" for j in range(rows.shape[1]))
    return "\n".join(fmt % tuple(r) for r in rows.tolist()) + "\n"


def _check_rows(rows: np.ndarray, min_cols: int, max_cols: int | None, what: str) -> np.ndarray:
    """Rows to write as a finite (N, C) float array, min_cols <= C <= max_cols; else ValueError."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.size == 0:
        return np.empty((0, max_cols or min_cols))
    too_wide = max_cols is not None and rows.shape[-1] > max_cols
    if rows.ndim != 2 or rows.shape[1] < min_cols or too_wide:
        limit = f"{min_cols}..{max_cols}" if max_cols else f">={min_cols}"
        raise ValueError(f"{what} rows must be (N, {limit}), got shape {rows.shape}")
    if not np.isfinite(rows).all():
        raise ValueError(f"{what} rows contain NaN or inf")
    return rows


def write_det(path: str | Path, rows: np.ndarray) -> None:
    """Write detections (N, 7..10) as 10-column det.txt (missing columns -1), atomically."""
    rows = _check_rows(rows, 7, 10, "detection")
    full = np.full((len(rows), 10), -1.0)
    full[:, : rows.shape[1]] = rows
    atomic_write_text(path, _format_rows(full, (0, 1)))


def write_gt(path: str | Path, rows: np.ndarray) -> None:
    """Write ground truth (N, 9) frame,id,x,y,w,h,conf,cls,vis, atomically."""
    rows = _check_rows(rows, 9, 9, "ground-truth")
    atomic_write_text(path, _format_rows(rows, (0, 1, 6, 7)))


def write_results(path: str | Path, rows: np.ndarray) -> None:
    """Write tracker output frame,id,x,y,w,h,score,-1,-1,-1 sorted by frame then id, atomically.

    Only the first 7 columns of `rows` (N, >=7) are written; the rest are MOT's -1 placeholders.
    """
    rows = _check_rows(rows, 7, None, "results")
    rows = rows[np.lexsort((rows[:, 1], rows[:, 0]))]
    full = np.full((len(rows), 10), -1.0)
    full[:, :7] = rows[:, :7]
    atomic_write_text(path, _format_rows(full, (0, 1)))


# --------------------------------------------------------------------------- features


# What np.load raises for a malformed file: its header is a Python literal, which numpy
# tokenizes and evaluates (SyntaxError, TokenError), then checks (ValueError, TypeError).
_NPY_ERRORS = (
    ValueError,
    TypeError,
    OverflowError,
    SyntaxError,
    TokenError,
    RecursionError,
    OSError,
    EOFError,
)
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # what np.load takes for an .npz archive


def read_features(path: str | Path, n_rows: int, det_path: str | Path | None = None) -> np.ndarray:
    """Appearance features (n_rows, D) float32 from .npy, row i belonging to detection row i."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "features file not found")
    with path.open("rb") as fh:
        magic = fh.read(4)
    if magic in _ZIP_MAGIC:  # np.load would open an .npz archive, and leak the file if corrupt
        raise InputError(path, "expected one .npy array, found an .npz archive")
    try:  # memory-mapped: a header promising more rows than the file holds allocates nothing
        with np.errstate(over="ignore"):  # memmap multiplies a huge shape; the size check fails
            feats = np.load(path, allow_pickle=False, mmap_mode="r")
    except _NPY_ERRORS as exc:
        raise InputError(path, f"not a readable .npy array ({_short(str(exc), 120)})") from None
    if feats.ndim != 2:
        raise InputError(
            path, f"features must be a 2-D array (rows, dims), got shape {feats.shape}"
        )
    if not np.issubdtype(feats.dtype, np.number) or np.issubdtype(feats.dtype, np.complexfloating):
        raise InputError(path, f"features must be real numbers, got dtype {feats.dtype}")
    if feats.shape[0] != n_rows:
        source = f"{det_path}" if det_path is not None else "the detections"
        raise InputError(
            path, f"{feats.shape[0]} feature rows but {source} has {n_rows} detection rows"
        )
    bad = ~np.isfinite(feats).all(axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise InputError(path, f"feature row {row} (0-based) has NaN or inf")
    with np.errstate(over="ignore"):  # a value beyond float32's range becomes inf: said below
        out = np.array(feats, dtype=np.float32, order="C")  # a copy: the file is not kept open
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        problem = f"feature row {row} (0-based) has a value beyond float32's range (3.4e38)"
        raise InputError(path, f"{problem}; features are read as float32")
    return out


# --------------------------------------------------------------------------- sequences


@dataclass(frozen=True)
class MotSequence:
    """What a MOTChallenge sequence folder holds; absent parts are None."""

    info: SeqInfo | None
    det: np.ndarray | None
    gt: np.ndarray | None
    path: Path


def check_frames(
    path: str | Path, frames: np.ndarray, seq_length: int, seqinfo_path: str | Path
) -> None:
    """InputError at the line of `path` whose frame exceeds seqinfo's seqLength, if any.

    `frames` is column 0 of what a reader returned for `path` (row i = data line i).
    """
    frames = np.asarray(frames)
    if len(frames) == 0 or frames.max() <= seq_length:
        return
    row = int(np.argmax(frames > seq_length))
    line = _data_lines(Path(path), "data")[1][row]  # error path only: find the line again
    raise InputError(
        path, f"frame {frames[row]:g} is beyond seqLength={seq_length} of {seqinfo_path}", line=line
    )


def frames_without_images(
    det: np.ndarray, det_path: str | Path, info: SeqInfo | None, seqinfo_path: str | Path
) -> int:
    """Frames a run without images steps through: seqLength of `info` (read from
    `seqinfo_path`), else det's last frame.

    Each costs a tracker update even when empty, so one large number must not ask for a long
    run of nothing: more than BLANK_FRAMES_FREE + BLANK_FRAMES_PER_ROW per row of `det` is an
    InputError at the line that asked (seqinfo's seqLength, else det's largest frame).
    """
    last = int(det[:, 0].max()) if len(det) else 0
    n_frames = info.seq_length if info is not None else last
    limit = BLANK_FRAMES_FREE + BLANK_FRAMES_PER_ROW * len(det)
    if n_frames <= limit:
        return n_frames
    problem = (
        f"a run without images of {n_frames} frames for {len(det)} detection rows (at most "
        f"{BLANK_FRAMES_FREE} + {BLANK_FRAMES_PER_ROW} per row = {limit} frames)"
    )
    if info is not None:
        file = _seqinfo_file(seqinfo_path)
        line = _key_line(read_text(file, "seqinfo.ini"), "seqLength")  # error path: read again
        raise InputError(file, f"seqLength={n_frames} asks for {problem}", line=line)
    row = int(np.argmax(det[:, 0]))
    line = _data_lines(Path(det_path), "detection")[1][row]
    raise InputError(det_path, f"frame {n_frames} asks for {problem}", line=line)


# Frame sizes tried, smallest first, for blank frames when only detections exist: boxes of
# real detectors are clipped to the image, so the smallest one holding every box is the size.
COMMON_SIZES = ((640, 480), (1280, 720), (1920, 1080), (2560, 1440), (3840, 2160))


def blank_frame_size(
    det: np.ndarray | None, det_path: str | Path | None = None, info: SeqInfo | None = None
) -> tuple[int, int]:
    """(width, height) of blank frames for detections without images: seqinfo's size when
    `info` is given, else a guess from the boxes of `det` (read from `det_path`): the smallest
    of COMMON_SIZES that holds every box, else the boxes' extent rounded up to even, at most
    MAX_SIDE a side (one stray box must not size a frame that cannot be allocated; a warning
    says so). No boxes: the smallest common size."""
    if info is not None:
        return info.width, info.height
    if det is None or not len(det):
        return COMMON_SIZES[0]
    x2, y2 = float((det[:, 2] + det[:, 4]).max()), float((det[:, 3] + det[:, 5]).max())
    for w, h in COMMON_SIZES:
        if x2 <= w and y2 <= h:
            return w, h
    if max(x2, y2) > MAX_SIDE:
        log.warning(
            "%s: boxes reach %gx%g; blank frames are at most %d px a side (give the size)",
            det_path,
            x2,
            y2,
            MAX_SIDE,
        )
    return min(int(np.ceil(x2 / 2) * 2), MAX_SIDE), min(int(np.ceil(y2 / 2) * 2), MAX_SIDE)


def load_sequence(seq_dir: str | Path) -> MotSequence:
    """Read seqinfo.ini, det/det.txt and gt/gt.txt of a sequence folder where present.

    Frames beyond seqinfo's seqLength are an InputError naming the det or gt file.
    """
    seq_dir = Path(seq_dir)
    if not seq_dir.is_dir():
        raise InputError(seq_dir, "sequence folder not found")
    ini = seq_dir / "seqinfo.ini"
    info = read_seqinfo(ini) if ini.is_file() else None
    tables: dict[str, np.ndarray | None] = {}
    for key, rel, reader in (("det", "det/det.txt", read_det), ("gt", "gt/gt.txt", read_gt)):
        file = seq_dir / rel
        if not file.is_file():
            tables[key] = None
            continue
        rows = reader(file)
        if info is not None:
            check_frames(file, rows[:, 0], info.seq_length, ini)
        tables[key] = rows
    return MotSequence(info=info, det=tables["det"], gt=tables["gt"], path=seq_dir)


# --------------------------------------------------------------------------- boxes and frames


def tlwh_to_xyxy(b: np.ndarray) -> np.ndarray:
    """(N, 4) top-left x, y, width, height -> (N, 4) x1, y1, x2, y2."""
    b = np.asarray(b, dtype=np.float64)
    out = b.copy()
    out[..., 2:4] = b[..., 0:2] + b[..., 2:4]
    return out


def xyxy_to_tlwh(b: np.ndarray) -> np.ndarray:
    """(N, 4) x1, y1, x2, y2 -> (N, 4) top-left x, y, width, height."""
    b = np.asarray(b, dtype=np.float64)
    out = b.copy()
    out[..., 2:4] = b[..., 2:4] - b[..., 0:2]
    return out


def mot_rows(frame: int, tracks: np.ndarray) -> np.ndarray:
    """One frame's tracks (M, 8) -> MOTChallenge rows (frame, id, x, y, w, h, score, -1, -1, -1)."""
    return np.column_stack(
        [
            np.full(len(tracks), frame),
            tracks[:, 4],
            xyxy_to_tlwh(tracks[:, :4]),
            tracks[:, 5],
            -np.ones((len(tracks), 3)),
        ]
    )


def clip_boxes(xyxy: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boxes (N, 4) x1,y1,x2,y2 clipped to the image; readers never clip, callers opt in."""
    out = np.asarray(xyxy, dtype=np.float64).copy()
    out[..., 0::2] = np.clip(out[..., 0::2], 0, width)
    out[..., 1::2] = np.clip(out[..., 1::2], 0, height)
    return out


def frame_index(frames: np.ndarray) -> dict[int, np.ndarray]:
    """Frame number -> row indices (in file order) for fast per-frame slicing."""
    frames = np.asarray(frames)
    if len(frames) == 0:
        return {}
    order = np.argsort(frames, kind="stable")
    values, starts = np.unique(frames[order], return_index=True)
    return {int(f): rows for f, rows in zip(values, np.split(order, starts[1:]), strict=True)}
