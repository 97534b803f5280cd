"""The viewer: a viser server drawing one scene at a time, with a panel to choose the scene and the
layer, light it or not, read the legend (or the confidence scale, or the errors' key), hide or
highlight classes, and read what a click picked.

viser is imported here only. Its own start-up banner and stop line are kept off the terminal (the
command prints the URL), its share button (a tunnel through viser's servers) is hidden, and a port
that viser would silently replace by the next free one is refused instead.
"""

from __future__ import annotations

import contextlib
import html
import io
import socket
import threading
from collections.abc import Iterator

import numpy as np
import viser

from jpseg.classes import NYU40_NAMES
from jpseg.errors import InputError
from jpseg.progress import NULL, Reporter
from jpseg.view import layers
from jpseg.view.display import camera, drawn, pick, shaded
from jpseg.view.glb import mesh_glb
from jpseg.view.layers import CONFIDENCE, ERROR_COLORS, ERROR_KINDS, ERRORS, LABELS, SCAN
from jpseg.view.scenes import Source, ViewScene, load_scene

NODE = "/scene"
NO_HIGHLIGHT = "(none)"
MARKER = (255, 0, 255)
HELP = "Click the scene to see a vertex's class, confidence and ground truth."


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """viser prints its banner and its stop line on stdout; keep both off it."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def check_port(host: str, port: int) -> None:
    """InputError when ``port`` (not 0: a free one) cannot be bound on ``host``."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise InputError(f"cannot serve on host {host!r}: {exc.strerror}") from None
    if port == 0:
        return
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # (as the server will)
        try:
            probe.bind(address)
        except OSError as exc:
            raise InputError(
                f"port {port} on {host} is in use ({exc.strerror}): choose another --port, or leave it "
                "out for a free one"
            ) from None


class Viewer:
    """A running viewer of ``sources`` (the first is shown; the panel chooses among them); open
    :attr:`url` in a browser, :meth:`stop` it at the end. The panel's controls are viser handles:
    setting ``layer.value`` (or ``shading``'s, ``highlight``'s, ``scene_choice``'s, a checkbox's of
    ``class_boxes`` by nyu40 id) does what choosing it in the panel does."""

    def __init__(
        self,
        sources: list[Source],
        host: str = "127.0.0.1",
        port: int = 0,
        max_faces: int = 1_000_000,
        reporter: Reporter = NULL,
    ) -> None:
        self.sources, self.max_faces, self.reporter = sources, max_faces, reporter
        self._lock = threading.RLock()
        self._stopped = threading.Event()
        self._building = False
        self._hidden: set[int] = set()
        first = load_scene(sources[0])  # (bad input fails before anything is served)
        check_port(host, port)
        with _quiet():
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if port and self.server.get_port() != port:  # (taken in the meantime: viser took the next)
            self.stop()
            raise InputError(f"port {port} on {host} is in use: choose another --port, or leave it out")
        self.host, self.port = host, self.server.get_port()
        try:
            self._panel()
            self._show(first)
        except BaseException:
            self.stop()
            raise
        self.server.scene.on_click()(lambda event: self.click(event.ray_origin, event.ray_direction))

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def labels(self) -> list[str]:
        """The scenes' names in the panel: their ids (and files, where two share an id)."""
        ids = [s.id for s in self.sources]
        return [s.id if ids.count(s.id) == 1 else f"{s.id} ({s.prediction})" for s in self.sources]

    def wait(self) -> None:
        """Block until :meth:`stop` (a KeyboardInterrupt gets through)."""
        while not self._stopped.wait(0.5):
            pass

    def stop(self) -> None:
        """Stop serving."""
        with _quiet():
            self.server.stop()
        self._stopped.set()

    # -- the panel ----------------------------------------------------------------------------

    def _panel(self) -> None:
        gui = self.server.gui
        gui.configure_theme(show_logo=False, show_share_button=False, control_width="medium")
        self.title = gui.add_markdown("")
        self.scene_choice = None
        if len(self.sources) > 1:
            self.scene_choice = gui.add_dropdown("Scene", self.labels, initial_value=self.labels[0])
            self.scene_choice.on_update(lambda _: self._choose_scene())
        self.layer = gui.add_dropdown("Layer", (LABELS,), initial_value=LABELS)
        self.shading = gui.add_checkbox(
            "Shading", True, hint="Light the mesh along the starting view, as the previews are lit."
        )
        self.key = gui.add_html("")
        self.highlight = gui.add_dropdown("Highlight", (NO_HIGHLIGHT,), initial_value=NO_HIGHLIGHT)
        self.classes = gui.add_folder("Show classes", expand_by_default=False)
        self._classes_order = self.classes.order
        self.picked = gui.add_markdown(HELP)
        for control in (self.layer, self.shading, self.highlight):
            control.on_update(lambda _: self._draw())

    def _choose_scene(self) -> None:
        source = self.sources[self.labels.index(self.scene_choice.value)]
        try:
            scene = load_scene(source)
        except InputError as exc:
            self.reporter.warn(str(exc))
            self.title.content = f"**{html.escape(source.id)}**: {html.escape(str(exc))}"
            return
        self._show(scene)

    def _show(self, scene: ViewScene) -> None:
        """Make ``scene`` the one drawn: its layers, legend controls and camera."""
        with self._lock:
            self._building = True
            self.scene, self.drawn = scene, drawn(scene.mesh, self.max_faces)
            self.rows = layers.legend(scene)
            self._hidden = set()
            self.layer.options = layers.available(scene)
            if self.layer.value not in self.layer.options:
                self.layer.value = LABELS
            self.highlight.options = (NO_HIGHLIGHT, *(r.name for r in self.rows))
            self.highlight.value = NO_HIGHLIGHT
            self._class_boxes()
            position, look_at, fov = camera(self.drawn.vertices)
            self.light = (look_at - position) / np.linalg.norm(look_at - position)
            self.server.initial_camera.position, self.server.initial_camera.look_at = position, look_at
            self.server.initial_camera.fov, self.server.initial_camera.up = fov, (0.0, 0.0, 1.0)
            for client in self.server.get_clients().values():
                client.camera.position, client.camera.look_at = position, look_at
            self.server.scene.remove_by_name("/picked")
            self.picked.content = HELP
            self.title.content = self._title()
            if self.drawn.note:
                self.reporter.info(f"{scene.id}: {self.drawn.note}")
            for note in scene.notes:
                self.reporter.warn(f"{scene.id}: {note}")
            self._building = False
            self._draw()

    def _class_boxes(self) -> None:
        """A checkbox per class of the legend (in a new folder where the last one was)."""
        self.classes.remove()
        self.classes = self.server.gui.add_folder(
            "Show classes", order=self._classes_order, expand_by_default=False
        )
        self.class_boxes = {}
        with self.classes:
            for row in self.rows:
                box = self.server.gui.add_checkbox(row.name, True)
                box.on_update(lambda event, nyu=row.nyu40_id: self._toggle(nyu, event.target.value))
                self.class_boxes[row.nyu40_id] = box

    def _toggle(self, nyu40_id: int, shown: bool) -> None:
        (self._hidden.discard if shown else self._hidden.add)(nyu40_id)
        self._draw()

    def _title(self) -> str:
        scene, kind = self.scene, "points" if self.drawn.is_points else "mesh"
        lines = [f"**{html.escape(scene.id)}**: {scene.mesh.num_vertices:,} vertices ({kind})"]
        scores = layers.scores(scene)
        if scores is not None and "miou" in scores:
            lines.append(
                f"against its ground truth: mIoU {scores['miou']:.1%}, accuracy {scores['accuracy']:.1%}"
            )
        lines += [f"*{html.escape(note)}*" for note in (self.drawn.note, *scene.notes) if note]
        return "  \n".join(lines)

    # -- the scene ----------------------------------------------------------------------------

    def _draw(self) -> None:
        """Draw the scene in the chosen layer, classes hidden and highlighted, lit or not."""
        if self._building:
            return
        with self._lock:
            scene, layer = self.scene, self.layer.value
            chosen = self.highlight.value
            highlighted = NYU40_NAMES.index(chosen) if chosen != NO_HIGHLIGHT else None
            colors, shown = layers.shown_classes(
                layers.layer_colors(scene, layer),
                layers.layer_labels(scene, layer),
                self._hidden,
                highlighted,
            )
            self.shown = shown[self.drawn.source]
            if self.shading.value:
                colors = shaded(self.drawn, colors, self.light)
            else:
                colors = colors[self.drawn.source]
            self.node = self._node(colors)
            self.key.content = self._key(layer)

    def _node(self, colors: np.ndarray) -> viser.GlbHandle | viser.PointCloudHandle | None:
        d, shown = self.drawn, self.shown
        if d.is_points and shown.any():
            return self.server.scene.add_point_cloud(
                NODE, d.vertices[shown], colors[shown], point_size=d.point_size, point_shading="flat"
            )
        faces = d.visible_faces(shown) if not d.is_points else d.faces
        if len(faces):
            return self.server.scene.add_glb(NODE, mesh_glb(d.vertices, faces, colors))
        self.server.scene.remove_by_name(NODE)
        return None

    def _key(self, layer: str) -> str:
        """The panel's key to the layer: its legend, the confidence scale or the errors' shares."""
        if layer == CONFIDENCE:
            return _confidence_scale(float(np.mean(self.scene.mesh.confidence)))
        if layer == ERRORS:
            shares = layers.scores(self.scene)
            cells = [
                f"{_swatch(tuple(rgb))} {kind} {shares[kind]:.1%}"
                for kind, rgb in zip(ERROR_KINDS, ERROR_COLORS.tolist(), strict=True)
            ]
            return f"<p>{' &nbsp; '.join(cells)}</p>{_legend(self.rows)}"
        if layer == SCAN:
            return f"<p>the scan's own colours</p>{_legend(self.rows)}"
        return _legend(self.rows)

    def click(self, origin: tuple[float, float, float], direction: tuple[float, float, float]) -> None:
        """What a click on the scene does (its ray, world coordinates): mark the vertex it picks
        and say in the panel what it is."""
        with self._lock:
            vertex = pick(self.drawn, self.shown, origin, direction)
            if vertex is None:
                self.picked.content = "Nothing there. " + HELP
                self.server.scene.remove_by_name("/picked")
                return
            self.picked.content = "  \n".join(layers.vertex_facts(self.scene, vertex))
            size = float(np.linalg.norm(np.ptp(self.drawn.vertices, axis=0))) / 150
            self.server.scene.add_icosphere(
                "/picked",
                radius=size,
                color=MARKER,
                position=tuple(self.scene.mesh.vertices[vertex].tolist()),
            )


def _swatch(rgb: tuple[int, int, int]) -> str:
    r, g, b = rgb
    return (
        f'<span style="display:inline-block;width:0.9em;height:0.9em;background:rgb({r},{g},{b});'
        'border:1px solid #888;vertical-align:middle"></span>'
    )


def _legend(rows: list[layers.LegendRow]) -> str:
    """The legend as an HTML table: swatch, class, share of the prediction (and of the ground truth,
    and the prediction's IoU, where there is ground truth)."""
    truth = any(r.truth_share is not None for r in rows)
    head = "<th></th><th align=left>class</th><th align=right>predicted</th>"
    head += "<th align=right>truth</th><th align=right>IoU</th>" if truth else ""
    body = []
    for r in rows:
        cells = f"<td>{_swatch(r.rgb)}</td><td>{r.name}</td><td align=right>{r.share:.1%}</td>"
        if truth:
            iou = "–" if r.iou is None else f"{r.iou:.2f}"
            cells += f"<td align=right>{r.truth_share:.1%}</td><td align=right>{iou}</td>"
        body.append(f"<tr>{cells}</tr>")
    return f'<table style="width:100%;font-size:0.8em"><tr>{head}</tr>{"".join(body)}</table>'


def _confidence_scale(mean: float) -> str:
    """The confidence colour map as a bar from 0 to 1, with the scene's mean."""
    stops = ", ".join(
        f"rgb({r},{g},{b})" for r, g, b in layers.confidence_colors(np.linspace(0, 1, 11)).tolist()
    )
    return (
        f'<div style="height:0.9em;background:linear-gradient(to right, {stops})"></div>'
        '<div style="display:flex;justify-content:space-between;font-size:0.8em">'
        "<span>0</span><span>confidence</span><span>1</span></div>"
        f'<p style="font-size:0.8em">mean {mean:.2f}</p>'
    )
