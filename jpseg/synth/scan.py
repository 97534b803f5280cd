"""The simulated scan of a modelled room and its reconstruction, as ScanNet made its meshes.

A hand-held structured-light sensor walks the room's trajectory. Each frame's depth and colour are
ray cast from the modelled room and pass through a sensor model: depth noise that grows with the
square of the distance, disparity quantisation, no return from glass, mirrors, very dark surfaces,
grazing angles and beyond the sensor's range, flying pixels and shadows at depth edges, per-frame
auto exposure and white balance, colour slightly misregistered to depth. The frames are fused
with drifting pose estimates (a smooth error of a few millimetres and a few tenths of a degree)
into a truncated signed distance volume (open3d's ``ScalableTSDFVolume``); marching cubes extracts
the surface, small islands are dropped and the rest is decimated to ScanNet's density, as ScanNet's
cleaning does. The reconstruction is the scene's mesh; the modelled room is only the source of its
ground truth (:func:`model_instance`: the modelled object nearest each fused vertex).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d
import open3d.core as o3c
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from jpseg.errors import InputError
from jpseg.render.images import Shader
from jpseg.render.raycast import Hits, RayCaster

#: The Structure sensor intrinsics ScanNet reports (depth 640x480, colour 1296x968).
DEPTH_SIZE = (640, 480)
COLOR_SIZE = (1296, 968)
DEPTH_INTRINSIC = np.array([[577.870605, 0, 319.5, 0], [0, 577.870605, 239.5, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
COLOR_INTRINSIC = np.array(
    [[1170.187988, 0, 647.75, 0], [0, 1170.187988, 483.75, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
)
#: Voxel edge (m) at ScanNet's density; a coarser grid spacing (tiny test rooms) scales it up.
VOXEL = 0.01
#: Truncation of the signed distance, in voxels.
TRUNCATION = 4.0
#: Frames fused at most per scan (every k-th tracked frame, at the depth camera's size at 1 cm voxels).
MAX_FUSED = 180
#: Depth the sensor returns (m): nearest, farthest range drawn per scan; and the farthest fused
#: (the noise beyond it is larger than the truncation).
NEAR = 0.4
FAR = (3.6, 4.6)
FUSED_DEPTH = 3.0
#: Structured light: baseline x focal length (m x px) and the disparity step (px).
BASELINE_FOCAL = 0.075 * 577.870605
DISPARITY_STEP = 1.0 / 8.0
#: A surface darker than this (luma 0..1) returns less and less depth.
DARK = 0.1
#: Cell of the vertex clustering that decimation starts with, in voxels.
CLUSTER = 1.5
#: Debris dropped before decimating (triangles), and pieces dropped after it (share of all triangles).
MIN_ISLAND = 400
ISLAND_SHARE = 0.008


@dataclass(frozen=True)
class Model:
    """The modelled room the sensor sees, in the frame of the trajectory: vertices (N, 3), faces
    (F, 3), baked vertex colours (N, 3) uint8, and which faces are glass or mirror (F,) bool."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    glass: np.ndarray


@dataclass
class Reconstruction:
    """The fused, cleaned and decimated surface and the poses it was fused with."""

    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (F, 3) int32
    colors: np.ndarray  # (N, 3) uint8
    normals: np.ndarray  # (N, 3) float64, pointing to the side the sensor saw
    poses: np.ndarray  # (K, 4, 4) the estimated camera-to-world poses (-inf where tracking was lost)
    fused: int  # frames fused
    seconds: dict[str, float]  # time spent: sensor frames, integration, extraction and cleaning


def voxel_for(spacing: float) -> float:
    """The fusion voxel for a mesh grid spacing: 1 cm at ScanNet's density, coarser for coarse rooms."""
    return max(VOXEL, spacing / 2.5)


class Sensor:
    """Depth and colour frames of a modelled room through a structured-light sensor model.

    A frame depends only on the pose, the frame's index and the scan's seed, so the fused frames
    and the ``.sens`` stream are the same frames whatever order they are made in.
    """

    def __init__(self, model: Model, seed: int) -> None:
        self.caster = RayCaster(model.vertices, model.faces)
        self.shader = Shader(model.faces, model.colors)
        self.seed = seed
        rng = np.random.default_rng([seed, 0x5E25])
        self.far = float(rng.uniform(*FAR))
        self.shift = tuple(int(s) for s in rng.integers(-2, 3, 2))  # colour-to-depth misregistration (px)
        self.exposure_phase = rng.uniform(0, 2 * np.pi, (4, 2))
        self.exposure_rate = rng.uniform(0.005, 0.03, (4, 2))
        luma = model.colors.astype(np.float64) @ np.array([0.299, 0.587, 0.114]) / 255.0
        self.target = float(np.median(luma))  # what auto exposure steers a frame's mean towards
        # per face: how likely it returns no depth (glass, mirrors, dark surfaces), and a fixed
        # threshold drawn smoothly over the surface, so the same patches drop out in every frame
        face_luma = luma[model.faces].mean(axis=1)
        dark = np.clip((DARK - face_luma) / DARK, 0.0, 1.0) * 0.9
        self.no_return = np.where(model.glass, 0.9, dark).astype(np.float32)
        centres = model.vertices[model.faces].mean(axis=1)
        k = rng.normal(0, 2 * np.pi / 0.15, (3, 3))
        ph = rng.uniform(0, 2 * np.pi, 3)
        field = np.sin(centres @ k.T + ph).sum(axis=1) / 3.0  # about -1..1, blobs of ~10 cm
        self.threshold = (0.5 + 0.5 * np.clip(field * 1.6, -1, 1)).astype(np.float32)

    def _gain(self, index: int, mean_luma: float) -> np.ndarray:
        """Auto exposure (towards the scan's mean brightness, partly) and a drifting white balance."""
        t = float(index)
        wave = np.sin(self.exposure_rate * t + self.exposure_phase)  # (4, 2)
        wave = wave.mean(axis=1)
        auto = np.clip((self.target / max(mean_luma, 1e-3)) ** 0.2, 0.8, 1.25)
        exposure = auto * np.exp(0.08 * wave[0])
        white = np.exp(0.035 * wave[1:])
        return exposure * white

    def frame(
        self, pose: np.ndarray, index: int, intrinsic: np.ndarray, size: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depth (H, W) float32 metres, 0 where the sensor returned none, and colour (H, W, 3) uint8,
        registered to the same pixels, of the frame ``index`` taken from ``pose``."""
        hits = self.caster.cast(intrinsic, pose, *size)
        return self.depth(hits, pose, index, intrinsic), self.color(hits, index)

    def color(self, hits: Hits, index: int) -> np.ndarray:
        """The colour image of ``hits`` as the sensor's auto exposure and white balance took it."""
        rgb = self.shader.shade(hits).color.astype(np.float32)
        hit = hits.hit
        mean = float(rgb[hit].mean() / 255.0) if hit.any() else self.target
        rgb *= self._gain(index, mean)[None, None, :]
        rgb = np.roll(rgb, self.shift, axis=(0, 1))
        return np.clip(rgb + 0.5, 0, 255).astype(np.uint8)

    def depth(self, hits: Hits, pose: np.ndarray, index: int, intrinsic: np.ndarray) -> np.ndarray:
        """The depth image of ``hits`` (cast from ``pose``) through the sensor model (0: no return)."""
        rng = np.random.default_rng([self.seed, index])
        hit = hits.hit
        z = np.where(hit, hits.depth, 0.0).astype(np.float32)
        h, w = z.shape
        # incidence: |n . d| of the unit ray, with the face normal taken into the camera frame
        x = (np.arange(w, dtype=np.float32) - intrinsic[0, 2]) / intrinsic[0, 0]
        y = (np.arange(h, dtype=np.float32) - intrinsic[1, 2]) / intrinsic[1, 1]
        n = hits.normal @ pose[:3, :3].astype(np.float32)
        cos = np.abs(n[..., 0] * x[None, :] + n[..., 1] * y[:, None] + n[..., 2])
        cos /= np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2)
        # noise grows with the square of the distance, partly correlated over blobs of pixels,
        # and more at grazing angles; then the disparity is quantised
        sigma = (0.0012 + 0.0019 * np.square(np.maximum(z - NEAR, 0.0))) / np.maximum(cos, 0.5)
        coarse = rng.normal(0, 1, (max(2, h // 8), max(2, w // 8))).astype(np.float32)
        smooth = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
        noisy = z + sigma * (0.5 * smooth + 0.5 * rng.standard_normal(z.shape, np.float32))
        disparity = np.round(BASELINE_FOCAL / np.maximum(noisy, NEAR) / DISPARITY_STEP) * DISPARITY_STEP
        depth = (BASELINE_FOCAL / np.maximum(disparity, DISPARITY_STEP)).astype(np.float32)
        # no return: glass, mirrors and dark patches (the same patches in every frame, more of
        # them at grazing angles), grazing incidence, out of range
        grazing = np.clip((0.35 - cos) / 0.25, 0.0, 1.0)
        tri = hits.triangle  # (-1 on a miss, which is lost below whatever it wraps onto here)
        p_drop = np.take(self.no_return, tri, mode="wrap") * (1.0 + grazing)
        lost = np.take(self.threshold, tri, mode="wrap") < p_drop
        lost |= rng.random(z.shape, np.float32) < grazing
        lost |= (z < NEAR) | (z > self.far) | ~hit
        # depth edges: flying pixels between the two surfaces, and the projector's shadow beside them
        filled = np.where(hit, z, self.far * 2).astype(np.float32)
        kernel = np.ones((3, 3), np.uint8)
        near, far = cv2.erode(filled, kernel), cv2.dilate(filled, kernel)
        edge = (far - near) > 0.04 + 0.03 * near
        u = rng.random(z.shape, np.float32) * DEPTH_SIZE[0] / w  # (a coarser image: fewer per edge)
        flying = edge & (u < 0.3) & (far < self.far)
        depth = np.where(flying, near + rng.random(z.shape, np.float32) * (far - near), depth)
        lost |= edge & (u > 0.3) & (u < 0.5)
        return np.where(lost, 0.0, depth).astype(np.float32)


def drifted(poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The poses a tracker estimates: each true camera-to-world pose moved by a rigid error that
    drifts smoothly along the scan (a few tenths of a degree about the trajectory's centre and up to
    about a centimetre; exact at the first frame). Lost frames stay -inf."""
    k = len(poses)
    s = np.linspace(0.0, 1.0, k)[:, None]
    freq = np.array([[1.0, 2.0, 3.0]])
    curves = []
    for amplitude in [np.radians(rng.uniform(0.1, 0.3))] * 3 + [rng.uniform(0.003, 0.01)] * 3:
        w = rng.normal(0, 1, 3) / np.array([1.0, 2.0, 3.0])
        ph = rng.uniform(0, 2 * np.pi, 3)
        c = (np.sin(2 * np.pi * freq * s + ph) * w).sum(axis=1)
        curves.append(amplitude * (c - c[0]) / max(np.abs(w).sum(), 1e-9))
    ax, ay, az, tx, ty, tz = curves
    valid = np.isfinite(poses).all(axis=(1, 2))
    centre = poses[valid, :3, 3].mean(axis=0) if valid.any() else np.zeros(3)
    out = poses.copy()
    for i in np.flatnonzero(valid):
        r = cv2.Rodrigues(np.array([ax[i], ay[i], az[i]]))[0]
        error = np.eye(4)
        error[:3, :3] = r
        error[:3, 3] = centre - r @ centre + np.array([tx[i], ty[i], tz[i]])
        out[i] = error @ poses[i]
    return out


def fusion_camera(voxel: float, intrinsic: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """The intrinsics (3, 3) and image size the frames are fused at: the depth camera's at 1 cm
    voxels, scaled down with a coarser voxel (a pixel then still covers about a voxel at 3 m)."""
    scale = min(1.0, VOXEL / voxel)
    w, h = (max(40, int(round(d * scale))) for d in DEPTH_SIZE)
    sx, sy = w / DEPTH_SIZE[0], h / DEPTH_SIZE[1]
    k = np.array(intrinsic[:3, :3], dtype=np.float64)
    k[0] *= sx
    k[1] *= sy
    k[0, 2] = (intrinsic[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (intrinsic[1, 2] + 0.5) * sy - 0.5
    return k, (w, h)


def reconstruct(
    sensor: Sensor,
    poses: np.ndarray,
    intrinsic: np.ndarray,
    spacing: float,
    max_vertices: int,
    rng: np.random.Generator,
) -> Reconstruction:
    """Fuse every k-th tracked frame of ``poses`` (true camera-to-world poses) with drifting pose
    estimates, extract the surface, drop islands and decimate it to about one vertex per
    ``spacing``^2 of surface (at most ``max_vertices``)."""
    voxel = voxel_for(spacing)
    estimated = drifted(poses, rng)
    valid = np.flatnonzero(np.isfinite(poses).all(axis=(1, 2)))
    step = max(1, int(np.ceil(len(valid) / MAX_FUSED)))
    frames = valid[int(rng.integers(step)) :: step]
    k, size = fusion_camera(voxel, intrinsic)
    camera = o3d.camera.PinholeCameraIntrinsic(size[0], size[1], k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel,
        sdf_trunc=TRUNCATION * voxel,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
    )
    seconds = {"sensor": 0.0, "integration": 0.0}
    for i in frames:
        t0 = time.perf_counter()
        depth, color = sensor.frame(poses[i], int(i), k, size)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(color),
            o3d.geometry.Image(depth),
            depth_scale=1.0,
            depth_trunc=FUSED_DEPTH,
            convert_rgb_to_intensity=False,
        )
        t1 = time.perf_counter()
        volume.integrate(rgbd, camera, np.linalg.inv(estimated[i]))
        seconds["sensor"] += t1 - t0
        seconds["integration"] += time.perf_counter() - t1
    t0 = time.perf_counter()
    mesh = volume.extract_triangle_mesh()
    del volume
    mesh = _clean(mesh, voxel, spacing, max_vertices)
    seconds["extraction and cleaning"] = time.perf_counter() - t0
    if len(mesh.triangles) == 0:
        raise InputError(f"the simulated scan of {len(frames)} frames fused no surface: give more frames")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.triangles, dtype=np.int32)
    colors = _voxel_noise(np.asarray(mesh.vertex_colors), rng)
    mesh.compute_vertex_normals()
    normals = np.asarray(mesh.vertex_normals, np.float64)
    return Reconstruction(vertices, faces, colors, normals, estimated, len(frames), seconds)


def _voxel_noise(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Fused colours (0..1) to uint8, with the noise a real fusion leaves in them and averaging
    over this simulation's frames removes: sensor noise, and a heavy tail of outliers (voxels
    coloured by a few misregistered frames, specular flecks)."""
    rgb = rgb + rng.normal(0, rng.uniform(0.01, 0.025), rgb.shape)
    odd = rng.random(len(rgb)) < rng.uniform(0.04, 0.12)
    rgb[odd] += rng.normal(0, 0.04, (int(odd.sum()), 3)) + rng.normal(0, 0.16, (int(odd.sum()), 1))
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def _clean(
    mesh: o3d.geometry.TriangleMesh, voxel: float, spacing: float, max_vertices: int
) -> o3d.geometry.TriangleMesh:
    """ScanNet's cleaning: drop the debris, decimate (vertex clustering at 1.5 voxels, then quadric
    edge collapse: 2.6 times faster than quadric alone, and as uneven a tessellation as ScanNet's),
    then drop the pieces that are small beside the largest."""
    _drop_islands(mesh, MIN_ISLAND)
    target = int(min(mesh.get_surface_area() / spacing**2, max_vertices) * 2)
    if len(mesh.triangles) > target:
        mesh = mesh.simplify_vertex_clustering(CLUSTER * voxel)
        mesh.remove_degenerate_triangles()
    if len(mesh.triangles) > target:
        mesh = mesh.simplify_quadric_decimation(target)
    mesh.remove_degenerate_triangles()
    _drop_islands(mesh, ISLAND_SHARE * len(mesh.triangles))
    return mesh


def _drop_islands(mesh: o3d.geometry.TriangleMesh, fewest: float) -> None:
    """Remove (in place) the pieces connected through shared vertices that have fewer than
    ``fewest`` triangles, and the vertices no triangle uses."""
    faces = np.asarray(mesh.triangles)
    if len(faces) == 0:
        return
    n = len(mesh.vertices)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    graph = coo_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    size = np.bincount(piece[faces[:, 0]], minlength=int(piece.max()) + 1)
    mesh.remove_triangles_by_mask(size[piece[faces[:, 0]]] < fewest)
    mesh.remove_unreferenced_vertices()


def nearest_faces(model: Model, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The modelled face nearest each point (M,) int64 and the distance to it (M,) (m)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.ascontiguousarray(model.vertices, np.float32)),
        o3c.Tensor(np.ascontiguousarray(model.faces, np.uint32)),
    )
    query = o3c.Tensor(np.ascontiguousarray(points, np.float32))
    result = scene.compute_closest_points(query)
    closest = result["points"].numpy().astype(np.float64)
    return result["primitive_ids"].numpy().astype(np.int64), np.linalg.norm(closest - points, axis=1)


def model_instance(model: Model, instance: np.ndarray, points: np.ndarray, voxel: float) -> np.ndarray:
    """The modelled instance (``instance`` per modelled vertex) nearest each reconstructed point,
    -1 where the point lies farther than 5 cm (or two voxels) from every modelled surface."""
    face, distance = nearest_faces(model, points)
    out = instance[model.faces[face, 0]].astype(np.int64)
    out[distance > max(0.05, 2 * voxel)] = -1
    return out
