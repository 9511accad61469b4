"""`experiment noise`: the paper's detection-noise study. Ground truth is degraded by the
noise protocol at levels A-D into det.txt files of derived sequence folders (images linked,
not copied), and CropTrack and ByteTrack run on each level."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from croptrack.data.perturb import NOISE_LEVELS, perturb
from croptrack.errors import InputError
from croptrack.experiments.report import Summary, write_outputs
from croptrack.experiments.sequences import ExperimentOptions, run_trackers
from croptrack.io.mot import read_gt, read_seqinfo, write_det

NOISE_TRACKERS = ("default", "croptrack", "bytetrack")


def gt_sequences(root: Path) -> list[Path]:
    """Sequence folders of `root` with gt/gt.txt and seqinfo.ini (the image size is needed)."""
    if not root.is_dir():
        raise InputError(root, "ground-truth folder not found")
    seqs = sorted(p for p in root.iterdir() if (p / "gt" / "gt.txt").is_file())
    if not seqs:
        raise InputError(root, "no sequences found (expected <seq>/gt/gt.txt)")
    for s in seqs:
        if not (s / "seqinfo.ini").is_file():
            raise InputError(s, "seqinfo.ini missing (the noise protocol needs the image size)")
    return seqs


def noisy_dataset(seqs: list[Path], level: str, folder: Path, seed: int) -> list[Path]:
    """Copies of `seqs` under `folder` with det/det.txt from the noise protocol at `level`.

    Sequence i uses seed `seed + i`, so a level's detections are the same in every run.
    """
    out = []
    for i, seq in enumerate(seqs):
        info = read_seqinfo(seq)
        target = folder / seq.name
        (target / "gt").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(seq / "seqinfo.ini", target / "seqinfo.ini")
        shutil.copyfile(seq / "gt" / "gt.txt", target / "gt" / "gt.txt")
        gt = read_gt(seq / "gt" / "gt.txt")
        det = perturb(gt, level, width=info.width, height=info.height, seed=seed + i)
        write_det(target / "det" / "det.txt", det)
        images, link = seq / info.im_dir, target / info.im_dir
        if images.is_dir() and not link.exists():
            os.symlink(images.resolve(), link, target_is_directory=True)
        out.append(target)
    return out


def noise(
    gt_root: Path,
    out: Path,
    options: ExperimentOptions,
    *,
    levels: str = "ABCD",
    seed: int = 0,
    paper: bool = True,
) -> Summary:
    """CropTrack vs ByteTrack at each noise level; `out/{table.*,noise.png,summary.json}`."""
    seqs = gt_sequences(gt_root)
    rows = []
    notes: list[str] = []
    computed, feature_ms = 0, 0.0
    for level in levels.upper():
        if level not in NOISE_LEVELS:
            raise InputError(level, f"unknown noise level (choose from {''.join(NOISE_LEVELS)})")
        level_dir = out / f"level-{level}"
        derived = noisy_dataset(seqs, level, level_dir / "data", seed)
        run = run_trackers(
            derived,
            NOISE_TRACKERS,
            embedder=options.embedder,
            cache=options.cache,
            out=level_dir,
            jobs=options.jobs,
            desc=f"level {level}",
            overrides=options.overrides,
        )
        rows += [{"level": level, **r} for r in run.rows()]
        computed += run.features_computed
        feature_ms = max(feature_ms, run.feature_ms_per_frame)
        notes += [n for n in run.notes if n not in notes]  # the levels share their images
    summary = Summary(
        kind="noise",
        title=options.title or f"Noise levels on {gt_root.name}",
        dataset=str(gt_root),
        command=options.command,
        embedder=options.embedder,
        sequences=[s.name for s in seqs],
        rows=rows,
        feature_ms_per_frame=feature_ms,
        features_computed=computed,
        paper="noise" if paper else None,
        plot="noise.png",
        notes=notes,
    )
    write_outputs(summary, out)
    return summary
