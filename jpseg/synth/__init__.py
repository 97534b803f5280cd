"""Procedural ScanNet-like indoor scenes in the exact ScanNet scan layout (``jpseg synth``)."""

from jpseg.synth.dataset import SynthSettings, generate_dataset
from jpseg.synth.scene import SynthScene, generate_scene

__all__ = ["SynthScene", "SynthSettings", "generate_dataset", "generate_scene"]
