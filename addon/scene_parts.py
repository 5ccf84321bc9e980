"""Scene building: the add-on's collection, materials, arena (floor, table, net), ball and paddles.

Everything the add-on creates carries the custom property `tts_role` (e.g. "ball", "paddle_1") and
lives in the "Table Tennis" collection, so re-running an operator finds and replaces only its own
objects and never touches the user's.
"""

from __future__ import annotations

import math

import bmesh
import bpy
from mathutils import Matrix

from .backend import ensure_sim_backend

ROOT_COLLECTION = "Table Tennis"
ROLE = "tts_role"


def collection(scene: bpy.types.Scene, name: str = ROOT_COLLECTION) -> bpy.types.Collection:
    """The add-on's collection `name` (a child of the root one), created and linked when missing."""
    root = next((c for c in scene.collection.children if c.get(ROLE) == "root"), None)
    if root is None:
        root = bpy.data.collections.new(ROOT_COLLECTION)
        root[ROLE] = "root"
        scene.collection.children.link(root)
    if name == ROOT_COLLECTION:
        return root
    child = next((c for c in root.children if c.get(ROLE) == name), None)
    if child is None:
        child = bpy.data.collections.new(f"TT {name}")
        child[ROLE] = name
        root.children.link(child)
    return child


def find(scene: bpy.types.Scene, role: str) -> bpy.types.Object | None:
    """The object the add-on made for `role` in this scene, if any."""
    return next((o for o in scene.objects if o.get(ROLE) == role), None)


def owned(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    return [o for o in scene.objects if ROLE in o]


def remove_object(obj: bpy.types.Object) -> None:
    """Delete one of the add-on's objects with its (unshared) data."""
    data = obj.data
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        for kind in ("meshes", "armatures", "curves", "cameras", "lights"):
            store = getattr(bpy.data, kind)
            if data.name in store and store[data.name] == data:
                store.remove(data)
                break


def material(
    name: str, rgba: tuple[float, float, float, float], roughness: float = 0.5
) -> bpy.types.Material:
    """A Principled material whose viewport colour matches, for Workbench renders: the add-on's own `name`
    made earlier (found by its tag, so a user's material of that name is never used), else a new one."""
    role = f"material {name}"
    mat = next((m for m in bpy.data.materials if m.get(ROLE) == role and m.library is None), None)
    if mat is None:
        mat = bpy.data.materials.new(name)
        mat[ROLE] = role
        if bpy.app.version < (5, 0, 0):
            mat.use_nodes = True  # always on from 5.0, where the property is deprecated
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = rgba
            bsdf.inputs["Roughness"].default_value = roughness
        mat.diffuse_color = rgba
        mat.roughness = roughness
    return mat


def _box(
    name: str, size: tuple[float, float, float], centre: tuple[float, float, float], mat
) -> bpy.types.Mesh:
    bm = bmesh.new()
    m = Matrix.Translation(centre) @ Matrix.Diagonal((*size, 1.0))
    bmesh.ops.create_cube(bm, size=1.0, matrix=m)
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(mat)
    return mesh


def _tag(obj: bpy.types.Object, role: str, coll: bpy.types.Collection) -> bpy.types.Object:
    obj[ROLE] = role
    coll.objects.link(obj)
    return obj


def build_arena(scene: bpy.types.Scene, missing_only: bool = False) -> list[bpy.types.Object]:
    """Floor, table (top, lines, legs) and net from sim_backend.world.dimensions; replaces an earlier arena,
    or with `missing_only` makes only the parts the scene lacks (the others are left as they are)."""
    ensure_sim_backend()
    from sim_backend.world.dimensions import FLOOR, NET, TABLE

    present = {o[ROLE] for o in owned(scene) if o[ROLE].startswith("arena_")}
    if not missing_only:
        for obj in owned(scene):
            if obj[ROLE].startswith("arena_"):
                remove_object(obj)
        present = set()
    table = ("TT Table", (0.02, 0.16, 0.38, 1.0), 0.4)
    line = ("TT Line", (0.95, 0.95, 0.95, 1.0), 0.5)
    leg = ("TT Leg", (0.05, 0.05, 0.05, 1.0), 0.5)
    floor = ("TT Floor", (0.42, 0.16, 0.12, 1.0), 0.7)
    net = ("TT Net", (0.9, 0.9, 0.92, 1.0), 0.5)
    L, W, top, th = TABLE.length_m, TABLE.width_m, TABLE.surface_z_m, TABLE.top_thickness_m
    parts = [
        ("arena_floor", "TT Floor", (FLOOR.length_m, FLOOR.width_m, 0.01), (0, 0, -0.005), floor),
        ("arena_table", "TT Table", (L, W, th), (0, 0, top - th / 2), table),
    ]
    # White lines: edges 2 cm, centre line 3 mm, a hair above the surface so they show.
    lz = top + 0.0005
    parts += [
        ("arena_line_side_0", "TT Line Side 0", (L, 0.02, 0.001), (0, -(W / 2 - 0.01), lz), line),
        ("arena_line_side_1", "TT Line Side 1", (L, 0.02, 0.001), (0, W / 2 - 0.01, lz), line),
        ("arena_line_end_0", "TT Line End 0", (0.02, W, 0.001), (-(L / 2 - 0.01), 0, lz), line),
        ("arena_line_end_1", "TT Line End 1", (0.02, W, 0.001), (L / 2 - 0.01, 0, lz), line),
        ("arena_line_centre", "TT Line Centre", (L, 0.003, 0.001), (0, 0, lz), line),
    ]
    inset = TABLE.leg_inset_m
    for i, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
        centre = (sx * (L / 2 - inset), sy * (W / 2 - 0.15), (top - th) / 2)
        parts.append((f"arena_leg_{i}", f"TT Leg {i}", (0.05, 0.05, top - th), centre, leg))
    net_size = (NET.thickness_m, NET.length_m(TABLE), NET.height_m)
    parts.append(("arena_net", "TT Net", net_size, (0, 0, top + NET.height_m / 2), net))
    missing = [part for part in parts if part[0] not in present]
    coll = collection(scene, "Arena") if missing else None
    return [
        _tag(bpy.data.objects.new(name, _box(name, size, centre, material(*mat))), role, coll)
        for role, name, size, centre, mat in missing
    ]


def restore_arena(scene: bpy.types.Scene) -> list[str]:
    """Make again the arena's parts missing from `scene`; returns what they are to the user, in this order:
    "table" (its top, lines or legs), "net", "floor" (empty when nothing was missing)."""
    made = {o[ROLE].removeprefix("arena_").split("_")[0] for o in build_arena(scene, missing_only=True)}
    pieces = {"table": "table", "line": "table", "leg": "table", "net": "net", "floor": "floor"}
    return [p for p in ("table", "net", "floor") if p in {pieces[m] for m in made}]


def _uv_sphere_mesh(name: str, radius: float, mats: list) -> bpy.types.Mesh:
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=radius)
    # A stripe on one half (the second material) so the ball's spin is visible.
    for face in bm.faces:
        face.material_index = 1 if face.calc_center_median().x > radius * 0.6 else 0
        face.smooth = True
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    for mat in mats:
        mesh.materials.append(mat)
    return mesh


def ball(scene: bpy.types.Scene, radius_m: float) -> bpy.types.Object:
    """The ball (found or made): a sphere of the recording's radius, rotation in quaternions."""
    obj = find(scene, "ball")
    if obj is None:
        mats = [material("TT Ball", (1.0, 0.45, 0.05, 1.0), 0.3), material("TT Ball Stripe", (1, 1, 1, 1))]
        obj = _tag(
            bpy.data.objects.new("TT Ball", _uv_sphere_mesh("TT Ball", radius_m, mats)),
            "ball",
            collection(scene, "Match"),
        )
        obj.rotation_mode = "QUATERNION"
    return obj


def ball_trail(scene: bpy.types.Scene, radius_m: float, n: int) -> list[bpy.types.Object]:
    """The ball's trail: `n` plain spheres of the ball's size (found or made; any beyond `n` removed), keyed
    by the bake a little behind the ball."""
    found = {o[ROLE]: o for o in owned(scene) if o[ROLE].startswith("ball_trail_")}
    for role, obj in found.items():
        if int(role.rsplit("_", 1)[1]) > n:
            remove_object(obj)
    out = []
    for j in range(1, n + 1):
        obj = found.get(f"ball_trail_{j}")
        if obj is None:
            mat = material("TT Ball Trail", (1.0, 0.72, 0.4, 1.0), 0.5)
            name = f"TT Ball Trail {j}"
            obj = _tag(bpy.data.objects.new(name, _uv_sphere_mesh(name, radius_m, [mat, mat])),
                       f"ball_trail_{j}", collection(scene, "Match"))  # fmt: skip
        out.append(obj)
    return out


def _paddle_mesh(name: str, dims: dict) -> bpy.types.Mesh:
    """Blade (red forehand face on +z, black backhand on -z) and a handle along -x: the paddle frame."""
    r, h = dims["blade_radius_m"], dims["blade_half_thickness_m"]
    red = material("TT Rubber Red", (0.75, 0.08, 0.08, 1.0))
    black = material("TT Rubber Black", (0.03, 0.03, 0.03, 1.0))
    wood = material("TT Wood", (0.78, 0.6, 0.38, 1.0))
    bm = bmesh.new()
    for sign, index in ((1.0, 0), (-1.0, 1)):
        made = bmesh.ops.create_cone(
            bm,
            cap_ends=True,
            segments=32,
            radius1=r,
            radius2=r,
            depth=h,
            matrix=Matrix.Translation((0, 0, sign * h / 2)),
        )
        for face in {f for v in made["verts"] for f in v.link_faces}:
            face.material_index = index
    length = dims["handle_length_m"]
    handle = bmesh.ops.create_cube(
        bm,
        size=1.0,
        matrix=Matrix.Translation((-(r + length / 2) + 0.005, 0, 0))
        @ Matrix.Diagonal(
            (length, 2 * dims["handle_half_width_m"], 2 * dims["handle_half_thickness_m"], 1.0)
        ),
    )
    for face in {f for v in handle["verts"] for f in v.link_faces}:
        face.material_index = 2
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    for mat in (red, black, wood):
        mesh.materials.append(mat)
    return mesh


def paddle(scene: bpy.types.Scene, player: int, dims: dict) -> bpy.types.Object:
    """Player `player`'s paddle (found or made), its origin and axes the recording's paddle frame."""
    role = f"paddle_{player}"
    obj = find(scene, role)
    if obj is None:
        name = f"TT Paddle {player}"
        obj = _tag(bpy.data.objects.new(name, _paddle_mesh(name, dims)), role, collection(scene, "Match"))
        obj.rotation_mode = "QUATERNION"
    return obj


def score_text(scene: bpy.types.Scene, label: str, index: int) -> bpy.types.Object:
    """A text object showing `label`, standing above the net and facing the -y side (the camera's)."""
    curve = bpy.data.curves.new(f"TT Score {index}", "FONT")
    curve.body = label
    curve.size = 0.22
    curve.align_x = "CENTER"
    curve.materials.append(material("TT Score", (1.0, 0.85, 0.1, 1.0)))
    obj = bpy.data.objects.new(f"TT Score {index}", curve)
    obj.location = (0.0, 0.0, 1.35)
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    return _tag(obj, f"score_{index}", collection(scene, "Match"))
