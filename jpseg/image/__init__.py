"""The 2D segmentation network and its training data."""
