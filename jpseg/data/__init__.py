"""Data files shipped with jpseg: the ScanNet label map and split lists, bundled weights."""
