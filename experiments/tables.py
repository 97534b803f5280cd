"""The paper's Tables 1, 3, 4 and 5 as rows: what each row trains or infers and the paper's numbers.

A row names its point-network inputs (``ablation``: a key of ``jpseg.points.config.ABLATIONS``, or
None for the 2D network alone through ``jpseg backproject --labels``), its pose source, the share
of the greedy synthetic view order it uses (``views``) and predict's window stride. Rows that ask
for the same ablation, source and views share one trained model per seed (Table 1's PointNet++ is
Table 3's xyz model, Table 1's joint row with SfM poses is Table 3's full row, and Table 1's with
synthetic poses is Table 5's 100 % row), so Table 4 only runs inference.

Table 1's DeepLab row labels the scan's own (SfM) views: the paper predicts "one frame sampled from
every 20 frames" of the trajectory, and 55.5 matches none of the authors' logged synthetic-view runs
(those are Table 5's DeepLab column, 50.3 ... 59.5). ``backproject --labels`` gives a vertex no view
saw the label of the nearest seen vertex; the authors' code left it at argmax 0, which counts as
wrong, so jpseg's DeepLab-only numbers gain where coverage is low.

Table 4 runs on the ``global`` model ($xyz$ + n + gc): the paper's 0.45 m number (62.2) is that row
of Table 3, not the full model's 68.2, so that is the model its strides were measured on.

Table 5 takes the first 10/30/50/100 % of the greedy view order as ``--max-views``: the paper varies
the number of images (6144 ... 61447 over the 312 val scenes, about 20 ... 197 a scene) and reports
the vertex coverage that results, so the count is the knob and ``--coverage`` (which fixes the
outcome) is not. The image network is the one trained on the full view set; the joint rows retrain
the point network on the features of each view set (as the paper's numbers come from networks
trained on them), the DeepLab-only rows only back-project. Two departures, both from the budget:
the ``cpu`` budget caps the greedy order at 40 views a room (every room reaches the cap), so its
100 % is 40 views and its shares 4/12/20/40, a sparser regime than the paper's (its coverage column
does not compare with 95.2 ... 98.8 %); and one count serves every room (a share of the mean count
when uncapped, as in ``full``), where the authors took the share of each scene's own order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from jpseg.points.settings import WindowSettings

#: The paper's column order (Tables 1-3) in jpseg's class names.
PAPER_CLASSES = tuple(
    "floor, wall, chair, sofa, table, door, cabinet, bed, desk, toilet, sink, window, picture, bookshelf, "
    "curtain, shower curtain, counter, refrigerator, bathtub, otherfurniture".split(", ")
)


@dataclass(frozen=True)
class Row:
    """One row of a paper table: what it runs and the paper's numbers for it."""

    table: str
    key: str  # file name of the row's result
    name: str  # as the paper names it
    paper: float  # the paper's mIoU (%), ScanNet val
    ablation: str | None = "full"  # None: the 2D network alone (backproject --labels)
    source: str = "synthetic"
    views: float = 1.0  # share of the greedy synthetic view order
    stride: float = WindowSettings.stride  # predict's window stride (m)
    paper_classes: tuple[float, ...] | None = None  # per-class IoU (%) in PAPER_CLASSES order
    paper_extra: dict = field(default_factory=dict)

    @property
    def trained(self) -> bool:
        """Whether the row trains a point network (else the 2D network's labels alone)."""
        return self.ablation is not None

    @property
    def model(self) -> tuple:
        """What picks a row's trained point models (one per seed): rows alike here share them."""
        return self.ablation, self.source, self.views


def _c(text: str) -> tuple[float, ...]:
    values = tuple(float(x) for x in text.split())
    assert len(values) == 20, text
    return values


# Per-class IoUs (%) as the paper prints them, in PAPER_CLASSES order. The full SfM row's (Tables 1
# and 3 print the same) average 68.7; the paper states 68.2.
XYZ = _c("93.7 72.2 80.7 66.0 62.1 34.1 43.4 66.2 48.0 81.7 54.3 39.6 8.1 67.1 30.8 34.2 50.2 30.9 73.9 34.3")
FULL_SFM = _c(
    "95.4 82.4 86.9 73.0 71.2 58.4 57.1 80.5 60.7 90.8 60.7 62.8 35.6 77.3 68.5 63.1 59.7 50.3 83.7 55.8"
)
FULL_SYN = _c(
    "95.5 84.0 87.9 72.5 71.1 60.1 65.5 80.9 61.0 87.0 60.4 63.2 39.2 78.0 72.4 64.4 60.1 46.1 77.5 57.4"
)
DEEPLAB = _c(
    "82.4 70.9 61.6 59.2 52.5 48.8 48.1 67.3 47.2 72.9 53.9 55.1 33.6 60.9 54.7 45.5 52.8 38.2 66.5 38.4"
)
XYZ_GC = _c(
    "93.8 72.0 80.8 72.9 60.5 39.6 48.3 69.9 51.9 74.0 54.0 41.4 9.8 63.1 53.7 50.9 55.0 40.2 77.7 33.4"
)
XYZ_N = _c(
    "94.0 75.4 83.9 69.5 65.2 38.1 51.4 68.4 51.7 82.9 55.9 47.5 17.3 73.3 59.2 42.1 58.7 42.1 80.3 42.3"
)
XYZ_N_GC = _c(
    "94.9 76.5 84.2 77.0 64.7 43.9 55.5 75.5 55.8 82.7 57.1 46.8 18.8 72.9 61.1 51.1 59.8 44.1 82.4 40.6"
)
XYZ_N_D = _c(
    "94.6 80.7 85.2 71.4 69.0 56.3 55.3 79.1 57.9 86.2 60.9 59.8 34.4 75.9 66.4 58.4 59.3 49.1 76.3 50.7"
)

TABLE1 = (  # Table 1: ScanNet val, the joint network against its parts
    Row("table1", "deeplab", "DeepLab", 55.5, ablation=None, source="sfm", paper_classes=DEEPLAB),
    Row("table1", "pointnet2", "PointNet++", 53.5, ablation="xyz", paper_classes=XYZ),
    Row("table1", "ours-sfm", "Ours w/ SfM poses", 68.2, source="sfm", paper_classes=FULL_SFM),
    Row("table1", "ours-syn", "Ours w/ syn poses", 69.2, paper_classes=FULL_SYN),
)

TABLE3 = (  # Table 3: the joint network's inputs; its full row is Table 1's SfM row (68.2), so SfM poses
    Row("table3", "xyz", "xyz", 53.5, ablation="xyz", paper_classes=XYZ),
    Row("table3", "xyz+gc", "xyz + gc", 57.1, ablation="xyz+gc", paper_classes=XYZ_GC),
    Row("table3", "xyz+n", "xyz + n", 60.0, ablation="normal", paper_classes=XYZ_N),
    Row("table3", "xyz+n+gc", "xyz + n + gc", 62.2, ablation="global", paper_classes=XYZ_N_GC),
    Row("table3", "xyz+n+d", "xyz + n + d", 66.3, ablation="xyz+n+d", source="sfm", paper_classes=XYZ_N_D),
    Row(
        "table3",
        "xyz+n+d+gc",
        "xyz + n + d + gc",
        68.2,
        ablation="full",
        source="sfm",
        paper_classes=FULL_SFM,
    ),
)

TABLE4 = tuple(  # Table 4: predict's window stride (window 1.5 m), inference only
    Row("table4", f"stride-{s}", f"{s} m", miou, ablation="global", stride=s)
    for s, miou in ((1.5, 59.5), (1.05, 60.8), (0.75, 61.8), (0.45, 62.2))
)

#: Table 5's columns: share of the greedy order, images, coverage (%), joint mIoU, DeepLab mIoU.
_TABLE5_PAPER = (
    (0.1, 6144, 95.2, 66.8, 50.3),
    (0.3, 18433, 98.3, 68.1, 56.3),
    (0.5, 30723, 98.6, 68.7, 58.3),
    (1.0, 61447, 98.8, 69.2, 59.5),
)
TABLE5 = tuple(  # Table 5: the first share of the greedy synthetic view order
    Row(
        "table5",
        f"{kind}-{round(100 * share)}",
        f"{label} {round(100 * share)} %",
        miou,
        ablation=ablation,
        views=share,
        paper_extra={"images": images, "coverage": coverage},
    )
    for share, images, coverage, joint, deeplab in _TABLE5_PAPER
    for kind, label, ablation, miou in (
        ("deeplab", "DeepLab", None, deeplab),
        ("joint", "Ours", "full", joint),
    )
)

TABLES: dict[str, tuple[Row, ...]] = {"table1": TABLE1, "table3": TABLE3, "table4": TABLE4, "table5": TABLE5}


@dataclass(frozen=True)
class Ordering:
    """A claim the paper's numbers make: row ``higher`` scores above row ``lower`` (keys of one table)."""

    table: str
    lower: str
    higher: str
    claim: str


ORDERINGS = (
    Ordering("table1", "pointnet2", "ours-sfm", "joint (SfM poses) beats PointNet++"),
    Ordering("table1", "deeplab", "ours-sfm", "joint (SfM poses) beats the 2D network alone"),
    Ordering("table1", "pointnet2", "ours-syn", "joint (synthetic poses) beats PointNet++"),
    Ordering("table1", "deeplab", "ours-syn", "joint (synthetic poses) beats the 2D network alone"),
    Ordering("table1", "ours-sfm", "ours-syn", "synthetic poses beat SfM poses"),
    Ordering("table3", "xyz", "xyz+gc", "the scene encoder (gc) helps xyz"),
    Ordering("table3", "xyz", "xyz+n", "normals help"),
    Ordering("table3", "xyz+n", "xyz+n+gc", "the scene encoder helps xyz + n"),
    Ordering("table3", "xyz+n", "xyz+n+d", "image features help"),
    Ordering("table3", "xyz+n+gc", "xyz+n+d+gc", "image features help with the scene encoder"),
    Ordering("table3", "xyz+n+d", "xyz+n+d+gc", "the scene encoder helps with image features"),
    *(
        Ordering("table4", f"stride-{a}", f"stride-{b}", f"stride {b} m beats {a} m")
        for a, b in ((1.5, 1.05), (1.05, 0.75), (0.75, 0.45))
    ),
    Ordering("table4", "stride-1.5", "stride-0.45", "overlapping windows (0.45 m) beat none (1.5 m)"),
    *(
        Ordering("table5", f"{kind}-{a}", f"{kind}-{b}", f"{label}: {b} % of the views beat {a} %")
        for kind, label in (("deeplab", "DeepLab"), ("joint", "joint"))
        for a, b in ((10, 30), (30, 50), (50, 100))
    ),
    *(
        Ordering("table5", f"deeplab-{a}", f"joint-{a}", f"joint beats DeepLab at {a} % of the views")
        for a in (10, 30, 50, 100)
    ),
)

#: shown under a table's title in RESULTS.md
NOTES = {
    "table5": "100 % is the budget's whole greedy order, capped at its `max_views` (`cpu`: 40 views a room, "
    "which every room reaches, so the shares are 4/12/20/40 views); the paper's 100 % is about 197 views a "
    "val scene (20/59/98/197), so its coverage column is a denser regime than a capped budget's. One view "
    "count serves every room; the authors took the share of each scene's own order.",
}

TITLES = {
    "table1": "Table 1: joint network against PointNet++ and the 2D network",
    "table3": "Table 3: the joint network's inputs",
    "table4": "Table 4: sliding-window stride",
    "table5": "Table 5: number of synthetic views (DeepLab-only numbers: the authors' logs)",
}
