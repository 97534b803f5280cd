"""``jpseg view``: labelled scenes in the browser, served by viser (the optional extra ``jpseg[view]``).

:mod:`.scenes` finds the scenes that PATHs name and reads the files their layers come from;
:mod:`.layers` turns those into per-vertex colours and the legend; :mod:`.display` into what the
browser draws (decimated past a face budget, shaded as the previews are, picked by a click's ray);
:mod:`.glb` writes a drawn mesh as the glTF binary viser sends; :mod:`.server` serves all of it with
its panel. Only :mod:`.server` imports viser, and nothing outside ``jpseg view`` imports this package.
"""
