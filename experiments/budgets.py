"""How big each experiment is: the corpus, the views, the two trainings and the seeds.

``cpu`` is sized for this project's shared 2-core CPU; ``full`` is the paper's setting for a GPU;
``--dry-run`` shrinks either to a tiny corpus and a few steps (same preset, same code paths).

cpu: 80 generated rooms (40 train / 20 val / 20 test), views 160x120, at most 40 greedy views a
scene (the bundled pipeline's count), the small image encoder for 20 epochs at 160x120 (200 steps
an epoch at 0.16 s, val on every 3rd view: ~15 min), the ``lite`` joint network for 2000 steps
(0.7 s a step, 4 validations on 20 rooms: ~30 min a seed), 2 seeds. Estimated CPU time on the
quiet 2-core machine (a busy one: up to twice), shared steps counted once: corpus ~5 min; a view
set (render + back-project 80 rooms) ~10-15 min; predict + eval of 20 test rooms ~2 min a row
and seed (less at larger strides).
  table1: corpus, synthetic and SfM view sets, image network, 3 point models x 2 seeds: ~4 h.
  table3: 4 more point models x 2 seeds after table1: ~4.5 h (alone: ~6.5 h).
  table4: after table3, 3 more strides on its xyz+n+gc models x 2 seeds: ~15 min.
  table5: 3 more view sets, 3 more point models x 2 seeds: ~3.5-4 h. All four: ~12-13 h.
  Measured (2026-12-16, beside other work): corpus 93 s; the synthetic view set 2.5 min to render
  and 3.3 min to back-project (80 rooms); the image network 45 min; an xyz model ~0.7 s a step.
cpu-image60: ``cpu`` with the image network trained 60 epochs instead of 20 (~2.3 h more), in a
work folder of its own: whether the 2D network (val mIoU 18.7 % after 20 epochs, still rising when
the LR reached 0) is what limits the rows that use image features. Run the rows it bears on, e.g.
``paper.py table1 --budget cpu-image60 --rows deeplab ours-sfm``.
full: 400 rooms (240 / 80 / 80), the paper's 640x480 views and every greedy pick, the large image
encoder at 640x480, the ``paper`` joint network for the default 501 epochs, 2 seeds (a GPU).
"""

from __future__ import annotations

from dataclasses import dataclass, replace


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
    view_size: str = "640x480"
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
            view_size="64x48",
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
    view_size="160x120",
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
