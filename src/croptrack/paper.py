"""Figures the paper reports, set beside this project's in the experiment reports.

A module of its own, free of heavy imports: the CLI's help lists the names.
"""

# The paper's CropTrack minus ByteTrack (its Tables "tracker benchmarks" and "ablation", and
# the noise figure), to set beside ours.
PAPER_DELTAS: dict[str, dict[str, float]] = {
    "TexCot22": {
        "HOTA": 2.06,
        "MOTA": 0.93,
        "AssA": 3.85,
        "IDF1": 4.30,
        "IDP": 4.31,
        "IDsw": -360,
        "Frag": -77,
    },
    "AgriSORT-Grapes": {
        "HOTA": 1.45,
        "MOTA": 0.73,
        "AssA": 2.57,
        "IDF1": 2.05,
        "IDP": 2.64,
        "IDsw": -14,
        "Frag": 14,
    },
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
