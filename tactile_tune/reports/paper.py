"""The papers' own numbers (Zhang et al., Entropy 2021; Bäuml & Tulbure, ICRA 2019), shown beside ours:
their data, not ours."""

# Glove paper (000), accuracy in %.
GLOVE_TABLE_1 = {  # config -> test top1, cluster top1, top3, cluster top3
    "before": (76.040, 80.282, 89.259, 90.233),
    "after": (80.098, 84.906, 92.723, 94.280),
}
GLOVE_TABLE_2 = {  # arch -> test top1, top3, cluster top1, cluster top3
    "resnet50": (78.926, 86.676, 81.454, 92.112),
    "resnet18": (77.671, 86.793, 81.806, 91.099),
    "resnet10_v1": (80.098, 92.723, 84.906, 94.280),
}
# The paper's "ResNet18 [14]" row is the number it credits to Sundaram et al. 2019, whose
# network had ResNet10-v1's 3x3/1 stem, so the row has two readings: the standard 7x7/2 stem
# (``resnet18``) and the 3x3 stem (``resnet18_3x3``).  Both are shown beside it.
GLOVE_TABLE_2_READINGS = {"resnet18_3x3": "resnet18"}


def glove_table_2(arch: str) -> tuple | None:
    """Table 2's row for ``arch``, or for the paper row it is a reading of; None if neither."""
    return GLOVE_TABLE_2.get(GLOVE_TABLE_2_READINGS.get(arch, arch))


def glove_table_3(arch: str, paper_epochs: int) -> float | None:
    """Table 3's test top-1 for ``arch`` (or the paper column it is a reading of) at ``paper_epochs``."""
    arch = GLOVE_TABLE_2_READINGS.get(arch, arch)
    if arch not in GLOVE_TABLE_3_ARCHS or paper_epochs not in GLOVE_TABLE_3:
        return None
    return GLOVE_TABLE_3[paper_epochs][GLOVE_TABLE_3_ARCHS.index(arch)]


GLOVE_TABLE_3 = {  # paper epochs -> test top1 of resnet50, resnet18, resnet10_v1
    1: (32.667, 33.554, 40.333),
    30: (60.445, 63.309, 67.220),
    50: (64.378, 66.872, 68.233),
    100: (72.487, 70.129, 77.114),
    200: (78.926, 77.671, 80.098),
}
GLOVE_TABLE_3_ARCHS = ("resnet50", "resnet18", "resnet10_v1")
# The rows and columns our reports show beside Tables 2 and 3: the paper's, with both readings of its ResNet18.
GLOVE_REPORTED_ARCHS = ("resnet50", "resnet18", "resnet18_3x3", "resnet10_v1")
GLOVE_DROPOUT_BEST = (0.4, 42.484, 64.255)  # p, val top1, val top3
GLOVE_T_GPU_S = 0.058  # Table 4; the paper does not say per what

# Material paper (001), 6-way accuracy in %.
NSHOT_TABLE_I = {
    "NK": (33.8, 57.0, 68.7),
    "Siamese": (66.7, 67.0, 75.6),
    "NN": (75.4, 84.4, 86.8),
    "OL-FCL": (67.0, 83.8, 88.8),
    "OL": (75.0, 87.5, 89.9),
    "OL-opt": (75.1, 87.6, 90.2),
    "OL-mean": (75.5, 87.9, 90.3),
}
# Table II: task -> method -> n -> (accuracy, sigma_R), sigma_R the std over the R = 10 runs within
# the split; the mean row's sigma_R is the average over the splits.
NSHOT_TABLE_II = {
    "hard": {
        "OL-mean": {1: (56.0, 5.5), 5: (75.1, 2.9), 10: (80.8, 2.1)},
        "NK": {1: (26.3, 4.3), 5: (43.8, 3.5), 10: (53.4, 5.2)},
    },
    "easy": {
        "OL-mean": {1: (90.4, 4.7), 5: (96.8, 0.6), 10: (97.3, 0.4)},
        "NK": {1: (43.7, 4.3), 5: (77.0, 3.6), 10: (89.8, 2.6)},
    },
    "mean": {
        "OL-mean": {1: (75.5, 5.5), 5: (87.9, 1.8), 10: (90.3, 1.3)},
        "NK": {1: (33.8, 5.3), 5: (57.0, 5.1), 10: (68.7, 3.4)},
    },
}
# Section IV-D, OL-mean against NK for n = 1..80: NK needs about 15x the samples to reach 1-shot
# OL-mean's accuracy, and where >90% is wanted, 10-shot OL-mean needs about 5x fewer samples than NK.
NSHOT_EFFICIENCY_1SHOT = 15
NSHOT_EFFICIENCY_90 = 5
NSHOT_EFFICIENCY_MAX_N = 80
