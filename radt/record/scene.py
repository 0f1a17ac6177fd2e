"""Scene events from environment objects: the Fetch arm's bodies from its MuJoCo model, the
U-maze's walls. Env modules are imported lazily, only by the caller's objects.

    model = env.unwrapped.model
    rec.emit(fetch_scene(model, data))                       # one merged mesh per body
    poses = np.stack([fetch_body_poses(model, data) for each state])   # -> Rollout.body_poses
"""

from __future__ import annotations

import numpy as np

from radt.envs import fetch as _fetch, maze as _maze

from .events import Mesh, Scene


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals: without normals Rerun leaves a mesh unshaded (invisible)."""
    n = np.zeros_like(vertices)
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _geom_mesh(model, g: int):
    """Geom `g` as a trimesh in its body's frame, or None for a type we do not draw (planes, hfields)."""
    import mujoco
    import trimesh

    t, size = int(model.geom_type[g]), model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        mesh = trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv].copy(), model.mesh_face[f0 : f0 + nf].copy(), process=False
        )
    elif t == G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    elif t == G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    elif t == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
    else:
        return None
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.quaternion_matrix(model.geom_quat[g])[
        :3, :3
    ]  # MuJoCo quats are wxyz, as trimesh's
    T[:3, 3] = model.geom_pos[g]
    mesh.apply_transform(T)
    return mesh


def fetch_scene(model, data=None, env: str = _fetch.SPEC.name, exclude_geoms=()) -> Scene:
    """One merged mesh per body that has visible geoms (alpha > 0), in the body's frame, named after
    the body; with `data`, the bodies' current poses too. Geoms of the world body (the table) are
    merged into a body named "world" at the identity pose. `exclude_geoms`: geom ids left out (the
    env's own avoid-box markers, which the recording draws from the prompt instead)."""
    import mujoco
    import trimesh

    skip = set(int(g) for g in exclude_geoms)
    per_body: dict[int, list] = {}
    for g in range(model.ngeom):
        if g in skip or model.geom_rgba[g, 3] <= 0:
            continue
        mesh = _geom_mesh(model, g)
        if mesh is not None:
            rgba = (np.clip(model.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
            mesh.visual.face_colors = np.tile(rgba, (len(mesh.faces), 1))
            per_body.setdefault(int(model.geom_bodyid[g]), []).append(mesh)
    meshes, bodies = [], []
    for b, parts in sorted(per_body.items()):
        merged = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        # one colour per body: the most common face colour of its geoms
        colors, counts = np.unique(merged.visual.face_colors, axis=0, return_counts=True)
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}"
        meshes.append(
            Mesh(
                name=name,
                vertices=merged.vertices,
                faces=merged.faces,
                color=colors[np.argmax(counts)],
                normals=vertex_normals(np.asarray(merged.vertices, np.float32), np.asarray(merged.faces)),
            )
        )
        bodies.append(b)
    poses = fetch_body_poses(model, data, bodies) if data is not None else None
    return Scene(env=env, meshes=meshes, body_poses=poses)


def scene_body_ids(model, scene: Scene) -> list[int]:
    """The MuJoCo body ids of a Scene's meshes, in order (to build matching Rollout.body_poses)."""
    import mujoco

    ids = []
    for m in scene.meshes:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, m.name)
        if b < 0:
            raise ValueError(f"scene mesh {m.name!r} is not a body of this MuJoCo model")
        ids.append(b)
    return ids


def fetch_body_poses(model, data, bodies=None) -> np.ndarray:
    """(n_bodies, 7) poses, quaternion wxyz then position xyz, of `bodies` (ids; all bodies if None)."""
    idx = np.arange(model.nbody) if bodies is None else np.asarray(bodies, np.int64)
    return np.concatenate([data.xquat[idx], data.xpos[idx]], axis=1).astype(np.float32)


def maze_scene(walls, cell_size: float | None = None, env: str = _maze.SPEC.name) -> Scene:
    """The maze's wall cells as 2-D boxes. `walls`: a maze env (its `walls()` method), the
    `(centres (W, 2), cell_size)` that method returns, or centres with `cell_size` given."""
    if hasattr(walls, "walls"):
        walls = walls.walls()
    elif hasattr(getattr(walls, "unwrapped", None), "walls"):
        walls = walls.unwrapped.walls()
    if isinstance(walls, tuple):
        walls, cell_size = walls
    centres = np.asarray(walls, np.float32).reshape(-1, 2)
    if cell_size is None or cell_size <= 0:
        raise ValueError(f"maze_scene: cell_size {cell_size!r}; expected the wall cells' side length > 0")
    sizes = np.full_like(centres, cell_size)
    return Scene(
        env=env,
        box_mins=centres - sizes / 2,
        box_sizes=sizes,
        box_colors=np.tile(np.array([120, 120, 140, 255], np.uint8), (len(centres), 1)),
    )
