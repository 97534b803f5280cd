"""Training loops for the 2D image network and the joint point network."""
