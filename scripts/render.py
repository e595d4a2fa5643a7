"""Renders glTF assets written by spinerig, side by side, headless (bpy, Workbench).

Usage:
  $SPINERIG_PYTHON scripts/render.py --out PNG [--views front,side,...] [--label TEXT]... [--band LO,HI | --frame belly] FILE...

Every FILE is imported once per view (front: the figure faces the camera; side: turned to show its
left side; back; three-quarter) and the copies are placed left to right: file-major, views within a
file. `--label` (one per FILE, optional) writes a caption under that file's copies. The orthographic
camera frames the deformed meshes, so the figures keep their true relative size. `--band LO,HI` zooms
in on the horizontal band between the fractions LO and HI of the meshes' height (0 = the lowest point,
1 = the highest), framed to the vertices inside it; `--tilt` raises or lowers the camera (degrees).
`--frame belly` is the band 0.62-1 seen from 40 degrees below: the belly of a figure bent forward
(used for docs/belly_smooth.png and docs/belly_slices.png at the roll's deepest key).
Each FILE is imported with Merge Vertices on: the figure stores each UV-seam point twice (as glTF must),
and split there Blender shades each UV island apart once the body bends, drawing a line along every seam.
Used for the README pictures (docs/rigs_rest.png, docs/figure1.png); see the README section.
"""
import argparse
import math
import sys

import bpy
from mathutils import Vector

VIEW_ANGLE = {"front": 0.0, "three-quarter": -35.0, "side": -90.0, "back": 180.0}
# Named close-ups: (band of the height, camera tilt in degrees).
FRAMES = {"belly": ((0.62, 1.0), -40.0)}


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--views", default="front", help="comma-separated: " + ", ".join(VIEW_ANGLE))
    p.add_argument("--label", action="append", default=[], help="caption per file, in order")
    p.add_argument("--width", type=int, default=1200)
    p.add_argument("--height", type=int, default=800)
    p.add_argument("--at", action="append", default=[],
                   help="per file, in order: `rest`, or ACTION@KEY to show that glTF animation at key index KEY "
                        "(one scene frame for all: every ACTION@KEY given must name the same key time)")
    p.add_argument("--band", help="LO,HI: frame only this band of the meshes' height (fractions, 0 = lowest point)")
    p.add_argument("--frame", choices=sorted(FRAMES), help="a named close-up (band and tilt): " + ", ".join(FRAMES))
    p.add_argument("--tilt", type=float, default=None,
                   help="camera elevation, degrees (negative: from below, e.g. -35 to see a bent figure's belly)")
    p.add_argument("files", nargs="+")
    a = p.parse_args(argv)
    a.views = [v.strip() for v in a.views.split(",") if v.strip()]
    if a.band and a.frame:
        p.error("give --band or --frame, not both")
    if a.frame:
        a.band, tilt = FRAMES[a.frame]
        a.tilt = tilt if a.tilt is None else a.tilt
    elif a.band:
        try:
            a.band = tuple(float(x) for x in a.band.split(","))
        except ValueError:
            a.band = ()
        if len(a.band) != 2 or not 0.0 <= a.band[0] < a.band[1] <= 1.0:
            p.error(f"--band {a.band!r} must be LO,HI with 0 <= LO < HI <= 1, e.g. 0.4,0.66")
    a.tilt = 8.0 if a.tilt is None else a.tilt
    for v in a.views:
        if v not in VIEW_ANGLE:
            p.error(f"unknown view {v!r}; use one of {', '.join(VIEW_ANGLE)}")
    if a.label and len(a.label) != len(a.files):
        p.error(f"{len(a.label)} labels for {len(a.files)} files; give one --label per file or none")
    if a.at and len(a.at) != len(a.files):
        p.error(f"{len(a.at)} --at for {len(a.files)} files; give one --at per file or none")
    return a


def import_copy(path, at=None):
    """Imports one glTF; returns (root objects of the import, meshes of the import). With `at` =
    ACTION@KEY, the import's armature plays that action and the scene frame goes to that key."""
    before = set(bpy.data.objects)
    actions_before = set(bpy.data.actions)
    bpy.ops.import_scene.gltf(filepath=path, merge_vertices=True)
    new = [o for o in bpy.data.objects if o not in before]
    new_actions = [x for x in bpy.data.actions if x not in actions_before]
    for o in new:
        if o.type == "ARMATURE" and o.animation_data:
            o.animation_data.action = None
    if at and at != "rest":
        name, _, key = at.rpartition("@")
        found = [x for x in new_actions if x.name == name or x.name.rsplit(".", 1)[0] == name]
        if not found:
            sys.exit(f"render.py: {path} has no animation {name!r} (actions: {[x.name for x in new_actions]})")
        action = found[0]
        frames = sorted({kp.co[0] for layer in action.layers for strip in layer.strips
                         for cb in strip.channelbags for fc in cb.fcurves for kp in fc.keyframe_points})
        for o in new:
            if o.type == "ARMATURE":
                ad = o.animation_data or o.animation_data_create()
                ad.action = action
                slots = [x for x in action.slots if x.target_id_type == "OBJECT"]
                if slots:
                    ad.action_slot = slots[0]
        bpy.context.scene.frame_set(int(round(frames[min(int(key), len(frames) - 1)])))
    for o in new:
        # The importer's bone-shape widget and end-site empties are not part of the picture.
        if o.type == "MESH" and not o.users_scene:
            continue
        if o.type == "EMPTY" or (o.type == "MESH" and o.parent is None and not o.modifiers):
            o.hide_render = True
    for o in new:
        # Workbench shows a material's viewport colour: take it from the glTF base colour.
        if o.type == "MESH":
            for slot in o.material_slots:
                m = slot.material
                bsdf = m and m.node_tree and m.node_tree.nodes.get("Principled BSDF")
                if bsdf:
                    m.diffuse_color = tuple(bsdf.inputs["Base Color"].default_value)
                    m.roughness = 0.6
    roots = [o for o in new if o.parent is None and o.users_scene]
    meshes = [o for o in new if o.type == "MESH" and not o.hide_render and o.users_scene]
    if not meshes:
        sys.exit(f"render.py: {path} has no mesh to render")
    return roots, meshes


def world_bounds(objs, band=None):
    """The box of the evaluated meshes' vertices; with band = (z0, z1), of those between those heights."""
    deps = bpy.context.evaluated_depsgraph_get()
    lo = Vector((math.inf,) * 3)
    hi = Vector((-math.inf,) * 3)
    for o in objs:
        ev = o.evaluated_get(deps)
        mesh = ev.to_mesh()
        for v in mesh.vertices:
            p = ev.matrix_world @ v.co
            if band and not band[0] <= p.z <= band[1]:
                continue
            lo = Vector(map(min, lo, p))
            hi = Vector(map(max, hi, p))
        ev.to_mesh_clear()
    return lo, hi


def import_views(a):
    """One imported copy per file and view, turned to that view; returns [(roots, meshes, file index)]."""
    copies = []
    for i, f in enumerate(a.files):
        for view in a.views:
            roots, meshes = import_copy(f, a.at[i] if a.at else None)
            for r in roots:
                # Blender's glTF import is Z-up with the figure facing -Y; turn about the vertical.
                r.rotation_mode = "XYZ"
                r.rotation_euler[2] += math.radians(VIEW_ANGLE[view])
            copies.append((roots, meshes, i))
    bpy.context.view_layer.update()
    return copies


def lay_out(copies, gap=0.12):
    """Places the copies left to right with a gap, each at its true height; returns every mesh and, per
    file index, the (left, right) x of its copies."""
    x = 0.0
    all_meshes = []
    span = {}
    for roots, meshes, i in copies:
        lo, hi = world_bounds(meshes)
        shift = Vector((x - lo.x, -0.5 * (lo.y + hi.y), 0.0))
        for r in roots:
            r.location += shift
        bpy.context.view_layer.update()
        left, _ = span.get(i, (x, None))
        span[i] = (left, x + (hi.x - lo.x))
        x += (hi.x - lo.x) + gap
        all_meshes += meshes
    return all_meshes, span


def add_labels(scene, labels, lo):
    """A text object under each file's copies, at (label, centre x); lowers lo.z to frame them."""
    for text, cx in labels:
        curve = bpy.data.curves.new(name=f"label {text}", type="FONT")
        curve.body = text
        curve.size = 0.045
        curve.align_x = "CENTER"
        obj = bpy.data.objects.new(f"label {text}", curve)
        obj.location = (cx, lo.y - 0.05, lo.z - 0.1)
        obj.rotation_euler = (math.radians(90), 0, 0)
        scene.collection.objects.link(obj)
    if labels:
        lo.z -= 0.14


def add_camera(scene, lo, hi, aspect, tilt_deg):
    """An orthographic camera in front (-Y), tilted down by tilt_deg, framing the box lo..hi."""
    cam_data = bpy.data.cameras.new("camera")
    cam_data.type = "ORTHO"
    cam = bpy.data.objects.new("camera", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    centre = 0.5 * (lo + hi)
    size = hi - lo
    cam_data.ortho_scale = 1.12 * max(size.x, size.z * aspect)
    tilt = math.radians(tilt_deg)
    dist = 6.0
    cam.location = centre + Vector((0.0, -dist * math.cos(tilt), dist * math.sin(tilt)))
    cam.rotation_euler = (math.radians(90) - tilt, 0.0, 0.0)
    cam_data.clip_end = 50.0


def set_up_render(scene, a):
    """Workbench with studio light, shadows, cavity and outlines on a light background, to a PNG."""
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "MATERIAL"
    shading.show_shadows = True
    shading.shadow_intensity = 0.35
    shading.show_cavity = True
    shading.cavity_type = "WORLD"
    shading.show_object_outline = True
    scene.display.render_aa = "8"
    world = bpy.data.worlds.new("world")
    world.color = (0.93, 0.94, 0.96)
    scene.world = world
    scene.render.resolution_x = a.width
    scene.render.resolution_y = a.height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 100
    scene.view_settings.view_transform = "Standard"  # true material colours, white background
    scene.render.dither_intensity = 0.0  # dither noise triples the PNG size
    scene.render.filepath = a.out


def main(argv):
    a = parse(argv)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    copies = import_views(a)
    all_meshes, span = lay_out(copies)
    lo, hi = world_bounds(all_meshes)
    if a.band:
        z0, z1 = (lo.z + f * (hi.z - lo.z) for f in a.band)
        lo, hi = world_bounds(all_meshes, (z0, z1))
        lo.z, hi.z = z0, z1
    add_labels(scene, [(a.label[i], 0.5 * (l + r)) for i, (l, r) in span.items()] if a.label else [], lo)
    add_camera(scene, lo, hi, a.width / a.height, a.tilt)
    set_up_render(scene, a)
    bpy.ops.render.render(write_still=True)
    print(f"rendered {a.out} ({len(copies)} figures, {a.width}x{a.height})")


if __name__ == "__main__":
    main(sys.argv[1:])
