"""How big each experiment is: the corpus, the views, the two trainings and the seeds.

``cpu`` is sized for this project's shared 2-core CPU; ``full`` is the paper's setting for a GPU;
``--dry-run`` shrinks either to a tiny corpus and a few steps (same preset, same code paths).

cpu: 80 generated rooms (40 train / 20 val / 20 test), views 160x120, at most 40 greedy views a
scene (the bundled pipeline's count), the small image encoder for 20 epochs at 160x120 (val on
every 3rd view), the ``lite`` joint network for 2000 steps (4 validations on 20 rooms), 2 seeds.
Shared steps run once: Table 1 makes the corpus, the synthetic and SfM view sets, the image network
and 3 point models a seed; Table 3 adds 4 point models, Table 4 3 more strides on Table 3's
xyz+n+gc models, Table 5 3 more view sets and 3 more point models.
cpu-image60: ``cpu`` with the image network trained 60 epochs instead of 20, in a work folder of its
own: whether the 2D network (val mIoU 18.7 % after 20 epochs, still rising when the LR reached 0) is
what limits the rows that use image features. Run the rows it bears on, e.g.
``paper.py table1 --budget cpu-image60 --rows deeplab ours-sfm``.
full: 400 rooms (240 / 80 / 80), the paper's 640x480 views and every greedy pick, the large image
encoder at 640x480, the ``paper`` joint network for the default 501 epochs, 2 seeds (a GPU).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from jpseg.render.options import RenderOptions, ViewSize


@dataclass(frozen=True)
class Budget:
    """How big a run of the tables is: the corpus, the views, the two trainings and the seeds."""

    name: str
    scenes: int
    val: float  # share of the scenes in val
    test: float  # share of the scenes in test
    seed: int = 0  # the corpus's seed
    spacing: float | None = None  # mesh grid spacing (None: the generator's default)
    frames: int | None = None  # trajectory frames a scene (None: from the path length)
    view_size: ViewSize = RenderOptions().view_size  # (the render stage's default)
    max_views: int | None = None  # cap on the greedy synthetic views (None: every pick)
    encoder: str = "large"  # `jpseg train image --encoder`
    image_args: tuple[str, ...] = ()  # further `jpseg train image` options
    preset: str = "paper"
    points_args: tuple[str, ...] = ()  # `jpseg train points` options
    seeds: int = 2

    def dry(self) -> Budget:
        """The same budget (image encoder, point preset) on 4 coarse rooms, tiny views, 2 steps."""
        image = ("--image-size", "64x48", "--epochs", "1", "--batch-size", "2")
        points = ("--steps", "2", "--val-every", "2", "--checkpoint-every", "1", "--batch-size", "2")
        return replace(
            self,
            scenes=4,
            val=0.25,
            test=0.25,
            spacing=0.15,
            frames=40,
            view_size=ViewSize(64, 48),
            max_views=4,
            image_args=image,
            points_args=points,
            seeds=1,
        )


_CPU = Budget(
    "cpu",
    scenes=80,
    val=0.25,
    test=0.25,
    view_size=ViewSize(160, 120),
    max_views=40,
    encoder="small",
    image_args=("--image-size", "160x120", "--epochs", "20", "--val-stride", "3"),
    preset="lite",
    points_args=("--steps", "2000", "--val-every", "500"),
)

BUDGETS = {
    "cpu": _CPU,
    "cpu-image60": replace(
        _CPU,
        name="cpu-image60",
        image_args=("--image-size", "160x120", "--epochs", "60", "--val-stride", "3"),
    ),
    "full": Budget(
        "full",
        scenes=400,
        val=0.2,
        test=0.2,
        image_args=("--image-size", "640x480", "--epochs", "20"),
        preset="paper",
        points_args=("--val-every", "2000"),
    ),
}
