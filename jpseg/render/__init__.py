"""Rendering a mesh into views: ray casting, camera poses, view sets."""
