"""What a texture is worth on a decimated mesh: generated rooms decimated to a tenth of their
triangles (large flat faces, as scanning apps export them), labelled once with their colours at the
vertices only and once with the fine mesh's colours baked into a texture atlas, beside the fine
mesh itself; mIoU and vertex accuracy of `jpseg predict` (the joint network) and of the 2D network
alone (`jpseg backproject --labels` on the same views), against the rooms' ground truth.

    python experiments/texture_gain.py [--work W] [--rooms 4] [--seed 4242] [--keep 0.1] [--cell 16]

Rooms come from `jpseg synth --seed SEED` (a seed no bundled weights were trained on). A room is
decimated by open3d's quadric decimation to ``--keep`` of its triangles. Every colour of the
decimated meshes is the fine mesh's colour at the closest point of its surface (interpolated in
the closest triangle): at each decimated vertex for the vertex-colour mesh, at each texel of a
per-triangle atlas cell of ``--cell`` x ``--cell`` texels for the textured one (a PLY in MeshLab's
layout). The colour error is the mean absolute difference (0..255 a channel) between a decimated
mesh's renders and the fine mesh's from the same three cameras. Ground truth of a decimated
vertex is the label of the fine mesh's closest triangle's nearest corner. The meshes and
predictions of one ``--keep`` and ``--cell`` live in ``W/keep<K>-cell<C>/``, the table in its
``report.md`` and every score in ``report.json``; a rerun reuses the meshes made with the same
settings and the finished predictions (predict --continue).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from jpseg.evaluate import confusion_matrix, summarize  # noqa: E402
from jpseg.io.benchmark import read_labels, write_labels  # noqa: E402
from jpseg.io.mesh import Mesh, Texture, ply_fields, read_mesh, vertex_count, write_ply  # noqa: E402
from jpseg.io.scannet import scene_from_path  # noqa: E402
from jpseg.render.cameras import look_at  # noqa: E402
from jpseg.render.images import Shader  # noqa: E402
from jpseg.render.raycast import RayCaster  # noqa: E402

KINDS = ("fine", "decimated, vertex colours", "decimated, texture")


def jpseg(*args: object) -> None:
    subprocess.run([sys.executable, "-m", "jpseg", *map(str, args)], check=True, cwd=REPO)


class Surface:
    """The fine mesh's colours and labels at the closest point of its surface."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray, labels: np.ndarray):
        import open3d as o3d

        self.faces, self.colors, self.labels = faces, colors.astype(np.float32), labels
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(vertices.astype(np.float32), faces.astype(np.uint32))

    def _closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import open3d as o3d

        got = self.scene.compute_closest_points(o3d.core.Tensor(points.astype(np.float32)))
        tri = got["primitive_ids"].numpy().astype(np.int64)
        uv = got["primitive_uvs"].numpy()
        return tri, np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], 1)

    def color(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) uint8: the barycentric mean of the closest triangle's corner colours."""
        out = np.empty((len(points), 3), np.uint8)
        for s in range(0, len(points), 1 << 20):
            tri, w = self._closest(points[s : s + (1 << 20)])
            rgb = np.einsum("pk,pkc->pc", w, self.colors[self.faces[tri]])
            out[s : s + len(tri)] = np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
        return out

    def label(self, points: np.ndarray) -> np.ndarray:
        """(P,) the label of the closest triangle's corner nearest to the closest point."""
        tri, w = self._closest(points)
        return self.labels[self.faces[tri, np.argmax(w, axis=1)]]


def bake_atlas(vertices: np.ndarray, faces: np.ndarray, surface: Surface, cell: int) -> Texture:
    """A per-triangle atlas: each face a ``cell`` x ``cell`` square, its corners 1.5 texels inside
    the square's lower-left half; each texel the surface colour at its point on the face (its
    barycentrics clamped to the triangle, so the filter's neighbours hold the face's colours too)."""
    side = int(np.ceil(np.sqrt(len(faces))))
    size = side * cell
    origin = np.stack([np.arange(len(faces)) % side, np.arange(len(faces)) // side], 1) * cell
    m = 1.5
    corners = np.array([[m, m], [cell - m, m], [m, cell - m]], np.float64)  # texels: x right, y down
    iy, ix = np.mgrid[0:cell, 0:cell]
    centre = np.stack([ix.ravel() + 0.5, iy.ravel() + 0.5], 1)
    e1, e2 = corners[1] - corners[0], corners[2] - corners[0]
    d = centre - corners[0]
    det = e1[0] * e2[1] - e1[1] * e2[0]
    w1 = (d[:, 0] * e2[1] - d[:, 1] * e2[0]) / det
    w2 = (e1[0] * d[:, 1] - e1[1] * d[:, 0]) / det
    w = np.clip(np.stack([1 - w1 - w2, w1, w2], 1), 0, None)
    w /= w.sum(1, keepdims=True)  # (cell², 3), the same for every face
    image = np.zeros((size, size, 3), np.uint8)
    for s in range(0, len(faces), 1 << 14):
        tri = vertices[faces[s : s + (1 << 14)]].astype(np.float64)  # (B, 3, 3)
        points = np.einsum("tk,bkc->btc", w, tri).reshape(-1, 3)
        rgb = surface.color(points).reshape(len(tri), cell * cell, 3)
        rows = (origin[s : s + len(tri), None, 1] + iy.ravel()).ravel()
        cols = (origin[s : s + len(tri), None, 0] + ix.ravel()).ravel()
        image[rows, cols] = rgb.reshape(-1, 3)
    texels = origin[:, None, :] + corners[None]
    uv = np.stack([texels[..., 0] / size, 1 - texels[..., 1] / size], -1).astype(np.float32)
    return Texture(uv, image)


def view_error(fine: Mesh, mesh: Mesh) -> float:
    """The mean absolute colour difference (0..255 a channel) between ``mesh``'s and the fine mesh's
    renders from the same three cameras inside the room, over the pixels both hit."""
    lo, hi = fine.vertices.min(0), fine.vertices.max(0)
    k = np.array([[260.0, 0, 160], [0, 260.0, 120], [0, 0, 1]])
    looks = (
        ((0.3, 0.3, 0.5), (0.8, 0.8, 0.3)),
        ((0.7, 0.3, 0.5), (0.2, 0.8, 0.3)),
        ((0.5, 0.7, 0.6), (0.5, 0.1, 0.2)),
    )
    errors = []
    for eye, target in looks:
        pose = look_at(lo + (hi - lo) * np.array(eye), lo + (hi - lo) * np.array(target))
        views = []
        for m in (fine, mesh):
            hits = RayCaster(m.vertices, m.faces).cast(k, pose, 320, 240)
            views.append(
                (Shader(m.faces, m.colors, texture=m.texture).shade(hits).color.astype(int), hits.hit)
            )
        both = views[0][1] & views[1][1]
        errors.append(np.abs(views[1][0] - views[0][0])[both].mean())
    return float(np.mean(errors))


def make_meshes(scene_dir: Path, out: Path, keep: float, cell: int) -> dict[str, Path]:
    """The room's three meshes and their ground-truth files (made once)."""
    import open3d as o3d

    scene = scene_from_path(scene_dir)
    paths = {
        KINDS[0]: scene_dir,
        KINDS[1]: out / f"{scene.id}_vertex.ply",
        KINDS[2]: out / f"{scene.id}_texture.ply",
    }
    gt = out / "gt" / f"{scene.id}_decimated.txt"
    if all(p.is_file() for p in paths.values()) and gt.is_file():
        return paths
    fine = read_mesh(scene.mesh_path)
    labels = scene.ground_truth()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(fine.vertices.astype(np.float64)),
        o3d.utility.Vector3iVector(fine.faces.astype(np.int32)),
    )
    small = mesh.simplify_quadric_decimation(int(len(fine.faces) * keep))
    small.remove_unreferenced_vertices()
    v = np.asarray(small.vertices, np.float32)
    f = np.asarray(small.triangles, np.int32)
    surface = Surface(fine.vertices, fine.faces, fine.colors, labels)
    colors = surface.color(v)
    out.mkdir(parents=True, exist_ok=True)
    write_ply(paths[KINDS[1]], ply_fields(v, colors), f)
    write_ply(paths[KINDS[2]], ply_fields(v, colors), f, texture=bake_atlas(v, f, surface, cell))
    write_labels(out / "gt" / f"{scene.id}_fine.txt", labels)
    write_labels(gt, surface.label(v))
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, default=Path("texture-gain"))
    ap.add_argument("--rooms", type=int, default=4)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--keep", type=float, default=0.1, help="Share of the triangles decimation keeps.")
    ap.add_argument("--cell", type=int, default=16, help="Texels a side of each triangle's atlas cell.")
    args = ap.parse_args()
    work = args.work.resolve()
    data = work / "data"
    jpseg("synth", data, "--scenes", args.rooms, "--seed", args.seed, "--val", 0, "--test", 0, "--quiet")
    rooms = sorted((data / "scans").iterdir())[: args.rooms]
    setting = work / f"keep{args.keep:g}-cell{args.cell}"  # the meshes and predictions of these settings
    confusions = {(kind, row): np.zeros((41, 41), np.uint64) for kind in KINDS for row in ("joint", "2D")}
    counts = {kind: [] for kind in KINDS}
    errors = {kind: [] for kind in KINDS[1:]}
    for room in rooms:
        paths = make_meshes(room, setting / "meshes", args.keep, args.cell)
        fine = read_mesh(scene_from_path(room).mesh_path)
        for kind in KINDS[1:]:
            errors[kind].append(view_error(fine, read_mesh(paths[kind])))
        for kind, mesh in paths.items():
            key = room.name if kind == KINDS[0] else mesh.stem
            out = setting / "out"
            jpseg("predict", mesh, "--out", out, "--continue", "--quiet")
            made = json.loads((out / "predictions" / f"{key}.json").read_text())
            jpseg(
                "backproject", mesh, "--out", out, "--labels", "--quiet",
                "--weights", made["image_weights"], "--source", made["source"],
            )  # fmt: skip
            gt_file = (
                setting / "meshes" / "gt" / f"{room.name}_{'fine' if kind == KINDS[0] else 'decimated'}.txt"
            )
            n = vertex_count(scene_from_path(room).mesh_path if kind == KINDS[0] else mesh)
            gt = read_labels(gt_file, n)
            counts[kind].append(n)
            for row, folder in (("joint", "predictions"), ("2D", "predictions-2d")):
                pred = read_labels(out / folder / f"{key}.txt", n)
                confusions[kind, row] += confusion_matrix(gt, pred)
    scores = {f"{kind} | {row}": summarize(c) for (kind, row), c in confusions.items()}
    lines = [
        f"# A texture on decimated rooms ({len(rooms)} generated rooms, seed {args.seed}, "
        f"{args.keep:g} of the triangles kept, {args.cell}x{args.cell} texels a triangle)",
        "",
        "| mesh | vertices (mean) | colour error to the fine views | joint mIoU | joint acc. "
        "| 2D mIoU | 2D acc. |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for kind in KINDS:
        j, d = scores[f"{kind} | joint"], scores[f"{kind} | 2D"]
        err = f"{np.mean(errors[kind]):.1f}" if kind in errors else "0"
        lines.append(
            f"| {kind} | {np.mean(counts[kind]):,.0f} | {err} | {100 * j['miou']:.1f} "
            f"| {100 * j['accuracy']:.1f} | {100 * d['miou']:.1f} | {100 * d['accuracy']:.1f} |"
        )
    (setting / "report.md").write_text("\n".join(lines) + "\n")
    (setting / "report.json").write_text(
        json.dumps(
            {"args": vars(args) | {"work": str(work)}, "scores": scores, "view_error": errors}, indent=1
        )
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
