"""jpseg: semantic labelling of indoor 3D meshes with a unified point-based framework."""

__version__ = "0.1.0"
