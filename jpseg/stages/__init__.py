"""Pipeline stages: each runs one step of the pipeline on one scene (render, backproject, predict,
evaluate), and the loop over scenes they share."""
