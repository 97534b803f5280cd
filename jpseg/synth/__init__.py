"""Procedural ScanNet-like indoor scenes in the exact ScanNet scan layout (``jpseg synth``).

Modules, from the bottom up: ``meshing`` (triangle grids, welding), ``appearance`` (materials and
their textures), ``lighting`` (baked lighting and the colour fusion leaves), ``parts`` (boxes,
cylinders, sheets, rounded and sagging; items and groups), ``furniture`` (the
per-class builders), ``layout`` (floor plan, walls, openings, non-overlapping placement),
``rooms`` (room types and their furnishing programs), ``trajectory`` (the hand-held camera path),
``scan`` (the sensor model, TSDF fusion, cleaning and decimation of the simulated scan, and the
modelled surface nearest each fused vertex), ``scene`` (the modelled room, then its scan annotated
by segments, aligned), ``writer`` (the ScanNet files), ``sensor`` (``.sens`` rendering) and
``dataset`` (many scenes, splits, resuming).
"""

from jpseg.synth.dataset import SynthSettings, generate_dataset
from jpseg.synth.scene import SynthScene, generate_scene

__all__ = ["SynthScene", "SynthSettings", "generate_dataset", "generate_scene"]
