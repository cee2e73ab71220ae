"""The paper's real-robot results (SPEC 7), to print beside ours: successes per scenario as (k, n)."""

from __future__ import annotations

PAPER_RESULTS: dict[str, dict[str, dict[str, tuple[int, int]]]] = {
    "WhiteboardWipe-v0": {
        "ACP": {"normal": (5, 5), "board_height": (4, 5), "table_height": (4, 5), "new_color": (5, 5), "narrow_eraser": (5, 5)},
        "DP w/ F": {"normal": (2, 5), "board_height": (1, 5), "table_height": (1, 5), "new_color": (1, 5), "narrow_eraser": (2, 5)},
        "DP": {"normal": (2, 5), "board_height": (0, 5), "table_height": (1, 5), "new_color": (1, 5), "narrow_eraser": (0, 5)},
    },
    "SkewerZucchini-v0": {
        "ACP": {"normal": (5, 5), "yellow": (5, 5), "thicker": (3, 5), "fork": (3, 5)},
        "DP w/ F": {"normal": (5, 5), "yellow": (4, 5), "thicker": (3, 5), "fork": (2, 5)},
        "DP": {"normal": (2, 5), "yellow": (2, 5), "thicker": (2, 5), "fork": (0, 5)},
    },
    "BulbInsertion-v0": {
        "ACP": {"normal": (10, 10), "table_height": (5, 5), "stiffer_socket": (4, 5)},
        "DP w/ F": {"normal": (4, 10), "table_height": (5, 5), "stiffer_socket": (3, 5)},
        "DP": {"normal": (0, 10), "table_height": (0, 5), "stiffer_socket": (0, 5)},
    },
}

# The in-the-wild study (SPEC 7): ACP on skewering in an unseen cluttered scene, by training data
# (15 diverse scenes, 630 demos, vs the 200 in-lab demos).
PAPER_WILD_RESULTS: dict[str, dict[str, tuple[int, int]]] = {
    "SkewerZucchini-v0": {"in-the-wild": (20, 20), "lab": (4, 20)},
}

# The policy variants of acp_umift and the rows of the paper's tables.
VARIANT_LABELS = {"acp": "ACP", "dp_force": "DP w/ F", "dp": "DP"}
POLICY_ORDER = ("ACP", "DP w/ F", "DP")
