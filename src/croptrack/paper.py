"""Figures the paper reports, set beside this project's in the experiment reports.

A module of its own, free of heavy imports: the CLI's help lists the names.
"""

TABLE1_KEYS = ("HOTA", "MOTA", "AssA", "IDF1", "IDP", "IDsw", "Frag")

_TABLE1_DATASETS = ("TexCot22", "AgriSORT-Grapes")

# The paper's Table 1 ("tracker benchmarks"), a row per method keyed by the name of the
# croptrack tracker that reimplements it: TABLE1_KEYS on each of _TABLE1_DATASETS in turn.
_TABLE1 = """
bytetrack   | 70.11 83.10 70.83 85.56 86.57 1380  974 | 44.59 47.57 50.78 57.64 76.41  37 193
fasttracker | 70.99 80.88 72.58 85.23 84.09 1342  871 | 46.58 48.33 50.13 60.10 68.98  56 130
agrisort    | 57.19 46.99 60.63 70.35 59.90 1411  870 | 43.90 30.13 46.09 55.00 50.68  82 236
pinesort    | 70.73 78.25 70.35 85.97 85.78 4640 1163 | 45.81 44.90 46.44 61.33 72.44 703 312
ntrack      | 72.25 84.13 74.81 89.95 90.74 1028  920 | 24.74 39.37 17.08 29.62 40.39 310 343
croptrack   | 72.17 84.03 74.68 89.86 90.88 1020  897 | 46.04 48.30 53.35 59.69 79.05  23 207
"""


def _figure(text: str) -> float:
    """A figure as the paper prints it: a count (IDsw, Frag) as an int, a percentage a float."""
    return float(text) if "." in text else int(text)


def _read_table1(text: str) -> dict[str, dict[str, dict[str, float]]]:
    """Table 1's rows as dataset -> method -> key -> figure."""
    table: dict[str, dict[str, dict[str, float]]] = {dataset: {} for dataset in _TABLE1_DATASETS}
    for line in text.strip().splitlines():
        method, *groups = line.split("|")
        for dataset, figures in zip(_TABLE1_DATASETS, groups, strict=True):
            row = map(_figure, figures.split())
            table[dataset][method.strip()] = dict(zip(TABLE1_KEYS, row, strict=True))
    return table


PAPER_TABLE1 = _read_table1(_TABLE1)

# The paper's names of the methods, for the tables.
PAPER_NAMES = {
    "bytetrack": "ByteTrack",
    "fasttracker": "FastTracker",
    "agrisort": "AgriSORT",
    "pinesort": "PineSORT",
    "ntrack": "NTrack",
    "croptrack": "CropTrack",
}


def _table1_delta(dataset: str) -> dict[str, float]:
    ours, base = PAPER_TABLE1[dataset]["croptrack"], PAPER_TABLE1[dataset]["bytetrack"]
    return {k: round(ours[k] - base[k], 2) for k in TABLE1_KEYS}


# The paper's CropTrack minus ByteTrack (Table 1 above, the ablation table and the noise
# figure), to set beside ours.
PAPER_DELTAS: dict[str, dict[str, float]] = {
    "TexCot22": _table1_delta("TexCot22"),
    "AgriSORT-Grapes": _table1_delta("AgriSORT-Grapes"),
    "noise A": {
        "HOTA": 2.86,
        "MOTA": -7.87,
        "AssA": 10.20,
        "IDF1": 8.40,
        "IDsw": -1054,
        "Frag": -108,
    },
    "noise B": {
        "HOTA": 5.73,
        "MOTA": 2.72,
        "AssA": 9.89,
        "IDF1": 10.25,
        "IDsw": -810,
        "Frag": -622,
    },
    "noise C": {"HOTA": 4.26, "MOTA": 1.96, "AssA": 7.52, "IDF1": 7.30, "IDsw": -523, "Frag": -404},
    "noise D": {"HOTA": 3.44, "MOTA": 1.39, "AssA": 6.30, "IDF1": 5.92, "IDsw": -339, "Frag": -251},
}
