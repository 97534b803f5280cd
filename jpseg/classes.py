"""The 20 ScanNet benchmark classes, the NYU40 palette and the nyu40 id <-> train index tables.

This module is the only place in jpseg that knows these numbers. Labels on disk are nyu40 ids
(0 = unannotated); inside networks they are train indices 0..19, with ``IGNORE_INDEX`` for
everything that is not one of the 20 classes.
"""

from __future__ import annotations

import numpy as np

#: nyu40 ids of the benchmark classes, in benchmark (VALID_CLASS_IDS) order.
VALID_CLASS_IDS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39)

#: Class names as ScanNet's evaluator spells them (it writes "refrigerator").
CLASS_NAMES: tuple[str, ...] = tuple(
    "wall, floor, cabinet, bed, chair, sofa, table, door, window, bookshelf, picture, counter, desk, "
    "curtain, refrigerator, shower curtain, toilet, sink, bathtub, otherfurniture".split(", ")
)

NUM_CLASSES = len(VALID_CLASS_IDS)
IGNORE_INDEX = 255
#: The evaluator's bucket for predictions outside the 20 ids.
UNKNOWN_ID = 40


#: NYU40 class names by id (index 0 = unannotated).
NYU40_NAMES: tuple[str, ...] = tuple(
    "unannotated, wall, floor, cabinet, bed, chair, sofa, table, door, window, bookshelf, picture, "
    "counter, blinds, desk, shelves, curtain, dresser, pillow, mirror, floor mat, clothes, ceiling, "
    "books, refrigerator, television, paper, towel, shower curtain, box, whiteboard, person, "
    "night stand, toilet, sink, lamp, bathtub, bag, otherstructure, otherfurniture, otherprop".split(", ")
)

#: ScanNet's ``create_color_palette``: one RGB triple per nyu40 id 0..40.
PALETTE = np.array(
    [
        (0, 0, 0), (174, 199, 232), (152, 223, 138), (31, 119, 180), (255, 187, 120), (188, 189, 34),
        (140, 86, 75), (255, 152, 150), (214, 39, 40), (197, 176, 213), (148, 103, 189),
        (196, 156, 148), (23, 190, 207), (178, 76, 76), (247, 182, 210), (66, 188, 102),
        (219, 219, 141), (140, 57, 197), (202, 185, 52), (51, 176, 203), (200, 54, 131),
        (92, 193, 61), (78, 71, 183), (172, 114, 82), (255, 127, 14), (91, 163, 138), (153, 98, 156),
        (140, 153, 101), (158, 218, 229), (100, 125, 154), (178, 127, 135), (120, 185, 128),
        (146, 111, 194), (44, 160, 44), (112, 128, 144), (96, 207, 209), (227, 119, 194),
        (213, 92, 176), (94, 106, 211), (82, 84, 163), (100, 85, 144),
    ],
    dtype=np.uint8,
)  # fmt: skip  # ScanNet's palette as its create_color_palette lists it
PALETTE.setflags(write=False)

#: nyu40 id (0..40) -> train index; IGNORE_INDEX where the id is not a benchmark class.
_NYU40_TO_INDEX = np.full(41, IGNORE_INDEX, dtype=np.uint8)
_NYU40_TO_INDEX[list(VALID_CLASS_IDS)] = np.arange(NUM_CLASSES)
_NYU40_TO_INDEX.setflags(write=False)
_INDEX_TO_NYU40 = np.array(VALID_CLASS_IDS, dtype=np.int32)
_INDEX_TO_NYU40.setflags(write=False)


def nyu40_to_index(ids: np.ndarray) -> np.ndarray:
    """Map nyu40 ids (any integer array) to train indices; everything else -> IGNORE_INDEX."""
    ids = np.asarray(ids)
    out = np.full(ids.shape, IGNORE_INDEX, dtype=np.uint8)
    inside = (ids >= 0) & (ids <= 40)
    out[inside] = _NYU40_TO_INDEX[ids[inside]]
    return out


def index_to_nyu40(indices: np.ndarray) -> np.ndarray:
    """Map train indices 0..19 to nyu40 ids (int32). Raises on out-of-range indices."""
    indices = np.asarray(indices)
    if indices.size and (indices.min() < 0 or indices.max() >= NUM_CLASSES):
        raise ValueError(f"train indices must lie in 0..{NUM_CLASSES - 1}")
    return _INDEX_TO_NYU40[indices]


def is_valid_id(ids: np.ndarray) -> np.ndarray:
    """Boolean mask: which nyu40 ids are one of the 20 benchmark classes."""
    return nyu40_to_index(ids) != IGNORE_INDEX


def not_nyu40(ids: np.ndarray) -> np.ndarray:
    """Which of integer ``ids`` are no nyu40 id (outside 0..40), as a bool mask."""
    return np.asarray(ids, np.int64).view(np.uint64) > UNKNOWN_ID  # (negative ids wrap round)


def palette_colors(ids: np.ndarray) -> np.ndarray:
    """RGB colours (uint8, shape + (3,)) for nyu40 ids; ids outside 0..40 are black."""
    ids = np.asarray(ids)
    out = np.zeros(ids.shape + (3,), dtype=np.uint8)
    inside = (ids >= 0) & (ids <= 40)
    out[inside] = PALETTE[ids[inside]]
    return out
