"""Inside Blender: each glTF package's material on a sphere, rendered with Cycles on the CPU.

    blender -b --factory-startup -noaudio --python bench/blender_scene.py -- \
        --environment ENV.exr --size 160 --samples 64 OUT_DIR PACKAGE.gltf...

bench/blender_gallery.py runs this (it bakes the packages first and makes the sheet); it uses
only Blender's own modules, so it runs in Blender's Python, not matc's.  For each package
NAME.gltf it writes OUT_DIR/NAME.exr: Blender's glTF importer reads the package (as any user
would), the imported quad is dropped and its material put on a smooth UV sphere (the sphere's
UV map is the glTF's TEXCOORD_0, and Cycles makes the tangents a normal map reads from it),
lit by matc's studio environment and its preview's two lights (which reflections do not see),
over matc's checker backdrop (which only the camera and refracted rays see), as in matc's
preview, seen by a perspective camera from the front, denoised
by OpenImageDenoise where Blender has it, written as scene-linear float EXR (Rec.709, matc's
linear space): the gallery maps it to the display with matc's own transform, so both sides of
the sheet are tone-mapped alike (not by Blender's Filmic beside matc's ACES).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import bpy

#: The camera: 6 units in front of the unit sphere, a 90 mm lens (on Blender's 36 mm sensor): the sphere
#: fills about 80 % of the frame's width, as in matc's preview.
CAMERA_DISTANCE, CAMERA_LENS = 6.0, 90.0
#: matc's preview backdrop (matc.run.preview: CHECKER_LIGHT, CHECKER_DARK, 8 cells across the image,
#: 2 units behind the sphere's centre), which the camera and refracted rays see and nothing else does:
#: so glass and water show the checker bent through them, as in the preview beside them.
CHECKER_LIGHT, CHECKER_DARK, CHECKER_CELLS, BACKDROP_BEHIND = 0.60, 0.25, 8, 2.0
#: matc's preview lights (matc.run.preview.PREVIEW_LIGHTS: directions towards the light in matc's
#: frame, x right, y up, z towards the camera; radiance they give a white surface facing them):
#: the key upper left front and a weaker one from behind, which light the diffuse part only.
PREVIEW_LIGHTS = (((-0.5, 0.6, 0.65), 0.8), ((0.4, 0.3, -0.85), 0.4))


def arguments() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="blender_scene.py")
    ap.add_argument("--environment", required=True, help="matc's studio lat-long EXR")
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("out")
    ap.add_argument("packages", nargs="+")
    return ap.parse_args(argv)


def clear_scene() -> None:
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for block in (bpy.data.meshes, bpy.data.materials, bpy.data.images, bpy.data.cameras, bpy.data.lights):
        for item in list(block):
            block.remove(item)


def world(environment: str) -> None:
    """matc's studio as the world.  matc's environment has z as its pole and
    its preview camera looks down -z with y up; Blender's camera here looks
    along +y with z up, so a Blender direction (x, y, z) reads matc's image
    at its direction (x, z, -y).  Blender's equirectangular look-up turns the
    other way round the pole (u = 1/2 - atan2(y, x) / 2pi, matc's 1/2 + atan2(y, x) / 2pi),
    so it finds that texel at (x, -z, -y): the key box upper left, the ceiling up."""
    w = bpy.data.worlds.new("matc studio")
    w.use_nodes = True
    nodes, links = w.node_tree.nodes, w.node_tree.links
    nodes.clear()
    coord = nodes.new("ShaderNodeTexCoord")
    split = nodes.new("ShaderNodeSeparateXYZ")
    neg_z, neg_y = nodes.new("ShaderNodeMath"), nodes.new("ShaderNodeMath")
    for n in (neg_z, neg_y):
        n.operation = "MULTIPLY"
        n.inputs[1].default_value = -1.0
    join = nodes.new("ShaderNodeCombineXYZ")
    env = nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(environment)
    env.image.colorspace_settings.name = "Linear"
    background, out = nodes.new("ShaderNodeBackground"), nodes.new("ShaderNodeOutputWorld")
    links.new(coord.outputs["Generated"], split.inputs[0])
    links.new(split.outputs["Z"], neg_z.inputs[0])
    links.new(split.outputs["Y"], neg_y.inputs[0])
    links.new(split.outputs["X"], join.inputs["X"])
    links.new(neg_z.outputs[0], join.inputs["Y"])
    links.new(neg_y.outputs[0], join.inputs["Z"])
    links.new(join.outputs[0], env.inputs["Vector"])
    links.new(env.outputs["Color"], background.inputs["Color"])
    links.new(background.outputs[0], out.inputs["Surface"])
    bpy.context.scene.world = w


def render_settings(size: int, samples: int) -> None:
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.seed = 0                       # the same noise each run
    # OpenImageDenoise where this Blender was built with it (Debian 12's is not); else the noise shows
    denoise = bool(getattr(bpy.app.build_options, "openimagedenoise", False))
    scene.cycles.use_denoising = denoise
    if denoise:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"     # linear: no view transform applied
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.color_mode = "RGB"


def camera() -> None:
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.data.lens = CAMERA_LENS
    cam.location = (0.0, -CAMERA_DISTANCE, 0.0)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)      # looking along +y, z up
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam


def lights() -> None:
    """matc's preview lights as sun lamps that reflections do not see (matc's reflection fragments
    see the environment, whose soft boxes stand for them).  A sun of strength E gives a white
    Lambertian surface facing it radiance E / pi, so E is pi times matc's light value."""
    from mathutils import Vector
    for i, (towards, value) in enumerate(PREVIEW_LIGHTS):
        sun = bpy.data.lights.new(f"matc light {i}", "SUN")
        sun.energy = math.pi * value
        sun.angle = 0.0
        lamp = bpy.data.objects.new(sun.name, sun)
        x, y, z = towards
        # a sun shines along its -Z: its +Z towards the light, matc's (x, y, z) being Blender's (x, -z, y)
        lamp.rotation_euler = Vector((x, -z, y)).normalized().to_track_quat("Z", "Y").to_euler()
        lamp.visible_glossy = False
        bpy.context.scene.collection.objects.link(lamp)


def backdrop() -> None:
    """A vertical emissive checker behind the sphere, seen by camera and transmission rays only (matc's
    reflections and ambient light see the environment, not the checker)."""
    depth = CAMERA_DISTANCE + BACKDROP_BEHIND
    cell = 2.0 * depth * 18.0 / CAMERA_LENS / CHECKER_CELLS     # the frame's width there (36 mm sensor)
    bpy.ops.mesh.primitive_plane_add(size=40.0, location=(0.0, BACKDROP_BEHIND, 0.0), rotation=(math.pi / 2, 0.0, 0.0))
    card = bpy.context.active_object
    for ray in ("diffuse", "glossy", "shadow", "volume_scatter"):
        setattr(card, f"visible_{ray}", False)
    material = bpy.data.materials.new("matc backdrop")
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    coord, shift, check = nodes.new("ShaderNodeTexCoord"), nodes.new("ShaderNodeVectorMath"), nodes.new("ShaderNodeTexChecker")
    emit, out = nodes.new("ShaderNodeEmission"), nodes.new("ShaderNodeOutputMaterial")
    # Cycles' checker mirrors its cells at 0 (abs of the cell index): an even number of cells further
    # out, matc's cell edges at x = 0 and z = 0.  Color1 is where the indices' sum is odd, which is
    # matc's dark cell.
    shift.operation = "ADD"
    shift.inputs[1].default_value = (100 * cell, 100 * cell, 0.0)
    check.inputs["Scale"].default_value = 1.0 / cell
    check.inputs["Color1"].default_value = (CHECKER_DARK,) * 3 + (1.0,)
    check.inputs["Color2"].default_value = (CHECKER_LIGHT,) * 3 + (1.0,)
    links.new(coord.outputs["Object"], shift.inputs[0])
    links.new(shift.outputs[0], check.inputs["Vector"])
    links.new(check.outputs["Color"], emit.inputs["Color"])
    links.new(emit.outputs[0], out.inputs["Surface"])
    card.data.materials.append(material)


def sphere():
    bpy.ops.mesh.primitive_uv_sphere_add(segments=96, ring_count=48, radius=1.0, location=(0.0, 0.0, 0.0))
    obj = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    # the UV seam (u = 0 and 1, where an untileable map's edges meet) faces away from the camera
    obj.rotation_euler = (0.0, 0.0, -math.pi / 2)
    return obj


def numpy_aliases() -> None:
    """Blender 3.4's glTF importer uses ``np.bool``, which numpy 1.24 (Debian 12's
    python3-numpy) removed; the builtin is what it meant."""
    import numpy
    if "bool" not in numpy.__dict__:
        numpy.bool = bool


def imported_material(package: str):
    """The material of the package's quad (the quad itself is removed)."""
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=package)
    material = None
    for obj in set(bpy.data.objects) - before:
        if obj.type == "MESH" and obj.data.materials:
            material = obj.data.materials[0]
        bpy.data.objects.remove(obj, do_unlink=True)
    return material


def main() -> int:
    args = arguments()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    numpy_aliases()
    clear_scene()
    world(str(Path(args.environment).resolve()))
    render_settings(args.size, args.samples)
    camera()
    lights()
    backdrop()
    ball = sphere()
    for package in args.packages:
        material = imported_material(str(Path(package).resolve()))
        if material is None:
            print(f"blender_scene: {package} has no material", file=sys.stderr)
            return 1
        ball.data.materials.clear()
        ball.data.materials.append(material)
        bpy.context.scene.render.filepath = str(out / f"{Path(package).stem}.exr")
        bpy.ops.render.render(write_still=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
