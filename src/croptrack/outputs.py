"""The output policy of every command that writes: what it may write, checked once before any work.

A command writes named entries (files, or folders it fills) inside one output folder OUT, and
nothing else:

- an output name is a plain name inside OUT, never a path (`check_name`);
- no output, and not OUT itself, is an input or lies inside one, compared after resolving
  symbolic links (an annotated `field.mp4` written beside the video `field.mp4` would replace
  it; files written into an image folder would become frames);
- an entry already in OUT is replaced only with `overwrite`, and only when a croptrack record in
  OUT lists it as written by an earlier run (`track`'s summary.json `outputs`, a batch's
  manifest, or the RECORD the other commands keep): a user's file of an output's name is never
  replaced, whatever the options.

`claim` checks all of it and returns the entries to replace; `remove` clears them before the
run writes its own; `write_record` keeps the record of commands without one of their own.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Collection, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from croptrack.errors import ConfigError
from croptrack.files import atomic_write_text

if TYPE_CHECKING:
    from croptrack.io.source import Source
    from croptrack.runs import TrackOptions

__all__ = [
    "RECORD",
    "STAGING",
    "check_inputs",
    "check_name",
    "check_out",
    "claim",
    "publish",
    "read_record",
    "remove",
    "run_inputs",
    "staging_folder",
    "write_record",
]

RECORD = "croptrack.json"  # what synth, perturb, convert, demo, tune and experiment wrote in OUT
STAGING = ".partial-"  # infix of the hidden folders an output is written into before `publish`
_NAME_BYTES = 200  # file systems allow 255 bytes a name; room is left for an extension
_RECORD_BYTES = 16 << 20  # a record is a short list; a larger file is no croptrack record


def check_name(name: str, what: str = "--name") -> str:
    """`name` if it is a plain file name: not empty, not . or .., no path separator or NUL, at
    most 200 bytes (so that <name>.mp4 fits a file system's name limit)."""
    bad = not name or name in (".", "..") or "\0" in name
    if bad or any(sep in name for sep in ("/", "\\", os.sep, os.altsep or "/")):
        raise ConfigError(
            f"{what} {name!r}: an output name is a plain file name inside the output folder, "
            "not a path; choose the folder with --out"
        )
    if len(os.fsencode(name)) > _NAME_BYTES:
        raise ConfigError(
            f"{what}: a name of at most {_NAME_BYTES} bytes, got {len(os.fsencode(name))}"
        )
    return name


def check_out(out: str | Path, what: str = "--out") -> Path:
    """`out` as a Path; ConfigError if it, or a folder it would be made in, is not a folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{what} {out}: is a file, not a folder; give a folder for the outputs")
    blocker = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise ConfigError(
            f"{what} {out}: {blocker} is a file, so no folder can be made below it; give a "
            "folder for the outputs"
        )
    return out


def read_record(path: str | Path) -> set[str]:
    """The entries a croptrack record (JSON with an `outputs` list of names) lists as written;
    empty when `path` is no such record (missing, not a regular file, not one of ours)."""
    path = Path(path)
    try:
        if not path.is_file() or path.stat().st_size > _RECORD_BYTES:
            return set()
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    outputs = data.get("outputs") if isinstance(data, dict) else None
    if not isinstance(outputs, list):
        return set()
    return {n for n in outputs if isinstance(n, str) and _plain(n)}


def write_record(out: str | Path, command: str, names: Iterable[str]) -> None:
    """OUT/RECORD: `names` (and the record itself) written by `command`, with the entries an
    earlier record listed that are still there."""
    out = Path(out)
    kept = {n for n in read_record(out / RECORD) if os.path.lexists(out / n)}
    outputs = sorted(kept | set(names) | {RECORD})
    text = json.dumps({"command": command, "outputs": outputs}, indent=2) + "\n"
    atomic_write_text(out / RECORD, text)


def claim(
    out: str | Path,
    names: Sequence[str],
    *,
    inputs: Iterable[str | Path | None] = (),
    recorded: Collection[str] = (),
    record: str = RECORD,
    overwrite: bool = False,
) -> list[str]:
    """Check that this run may write `names` (relative paths of plain names) into `out`.

    ConfigError (one line, before any work) if `out` is a file, a name is a path, an output or
    `out` is, lies inside or holds one of `inputs`, or an entry of an output's name exists that
    `recorded` (the names `record` lists) does not hold; or, without `overwrite`, if earlier
    results exist. Returns the existing entries, for the caller to `remove` or resume.
    """
    out = check_out(out)
    for n in names:
        for part in n.split("/"):
            check_name(part)
    check_inputs(out, names, [Path(p) for p in inputs if p is not None and str(p)])
    existing = [n for n in names if os.path.lexists(out / n)]
    foreign = [n for n in existing if n not in recorded]
    if foreign:
        raise ConfigError(
            f"{out / foreign[0]}: exists and no croptrack run wrote it (its {record} does not "
            "list it), so it is never replaced, also with --overwrite; move it away, or choose "
            "another --out"
        )
    if existing and not overwrite:
        raise ConfigError(
            f"{out}: holds the results of an earlier run ({', '.join(existing)}); pass "
            "--overwrite to replace them, or choose another --out"
        )
    return existing


def check_inputs(out: Path, names: Sequence[str], inputs: list[Path]) -> None:
    """No output is an input or holds one, and OUT lies in no input (paths resolved). Work grows
    with the inputs times their depth: each input's folders are looked up among the outputs."""
    home = out.resolve()
    targets = {(out / n).resolve(): out / n for n in names}
    for given in inputs:
        p = given.resolve()
        if p in targets:
            raise ConfigError(
                f"the output {targets[p]} would replace the input {given}, which this run "
                "reads; choose another --out or --name"
            )
        holder = next((targets[q] for q in p.parents if q in targets), None)
        if holder is not None:
            raise ConfigError(
                f"{holder}: the output would replace the folder that holds the input "
                f"{given}; choose another --out"
            )
        if home.is_relative_to(p):
            what = "is" if home == p else "lies inside"
            raise ConfigError(
                f"--out {out}: {what} the input {given}, which the outputs would change; "
                "choose an output folder outside it"
            )


def run_inputs(source: str | Path, src: Source, options: TrackOptions) -> list[Path]:
    """What a tracking run reads, for `claim`: the video or image folder (a sequence folder's
    image folder, gt/ and seqinfo.ini, not the folder itself), det.txt and the features beside
    it, a YAML config, and the model files a detector or embedder spec names."""
    paths = [src.det_path, src.seqinfo_path]
    root = Path(source)
    if root.is_dir() and ((root / "seqinfo.ini").is_file() or (root / "img1").is_dir()):
        im_dir = src.seqinfo.im_dir if src.seqinfo is not None else "img1"
        paths += [root / im_dir, root / "gt", root / "seqinfo.ini"]
    elif root.exists():
        paths.append(root)
    if src.det_path is not None:
        paths.append(src.det_path.with_suffix(".npy"))  # the `precomputed` embedder's features
    for spec in (options.config_name, options.detector, options.embedder):
        if spec:  # a YAML file, or the file after a prefix: onnx:MODEL.onnx?conf=0.3
            paths += [Path(spec), Path(spec.split(":", 1)[-1].partition("?")[0])]
    return [p for p in paths if p is not None and os.path.lexists(p)]


def remove(out: str | Path, names: Iterable[str]) -> None:
    """Delete OUT's entries `names` (files, or folders with what they hold)."""
    for n in names:
        path = Path(out) / n
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def staging_folder(final: Path) -> Path:
    """A new hidden name beside `final` to write it under until it is complete (`publish`)."""
    return final.with_name(f".{final.name}{STAGING}{uuid.uuid4().hex[:8]}")


def publish(staging: Path, final: Path) -> None:
    """Replace `final` by the complete `staging` folder: a reader sees the old or the new one."""
    old = final.with_name(f".{final.name}{STAGING}old-{uuid.uuid4().hex[:8]}")
    if not os.path.lexists(final):
        staging.rename(final)
        return
    final.rename(old)
    staging.rename(final)
    if old.is_dir() and not old.is_symlink():
        shutil.rmtree(old, ignore_errors=True)  # published: a leftover is a stale staging name
    else:
        old.unlink(missing_ok=True)


def _plain(name: str) -> bool:
    parts = name.split("/")
    return all(p and p not in (".", "..") and "\0" not in p and "\\" not in p for p in parts)
