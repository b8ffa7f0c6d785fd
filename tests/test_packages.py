"""The glTF 2.0 and MaterialX packages of a texture set (matc.backends.packages):
checked by the Khronos glTF validator (npm gltf-validator, which .ci/test
installs into .ci/node_modules) and by MaterialX's own validate() (the test
extra's materialx), on sets of real files baked here."""
from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import matc
from matc import api
from matc.backends.packages import Package, package_bytes, package_problems, write_package
from matc.diagnostics import MatcError
from matc.engines.bands import BakeSettings
from matc.run.texture_set import TextureSet, WrittenMap

ROOT = Path(__file__).resolve().parent.parent
VALIDATE_JS = ROOT / "tests" / "packages_support" / "gltf_validate.js"
NODE_MODULES = ROOT / ".ci" / "node_modules"
MARBLE = str(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat")
UV_MATERIAL = 'material uvs { output color(front: geometry("map_u", "map_v", "")) }\n'


# --------------------------------------------------------------------------- sets of real files


def _bake(source, out, **settings):
    res = api.bake_texture(source, str(out), settings=BakeSettings(engine="numpy", **settings))
    assert res.exit_status() == 0, res.diagnostics
    return res


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio
    h, w, _ = rgb.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, 3, oiio.UINT8))
    assert out.write_image(np.ascontiguousarray(rgb, dtype=np.float32))
    out.close()


def _normal_from_height(height_exr: Path, out: Path) -> None:
    """An OpenGL (+Y) normal map of a baked height: rows run down the image, so +V is -row."""
    import OpenImageIO as oiio
    h = oiio.ImageBuf(str(height_exr)).get_pixels(oiio.FLOAT)[..., 0].astype(np.float64)
    d_row, d_col = np.gradient(h * h.shape[1])
    n = np.dstack([-d_col, d_row, np.ones_like(h)])
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    _write_rgb(out, n * 0.5 + 0.5)


def _set(directory: Path, size=16, name="marble", normal=True, height=True, meta=None) -> TextureSet:
    """albedo (the lit colour, standing in for it), normal and height of marble, as files."""
    directory.mkdir(parents=True, exist_ok=True)
    meta = meta or {}
    maps = []
    albedo = directory / f"{name}_albedo.png"
    _bake(MARBLE, albedo, width=size, height=size)
    maps.append(WrittenMap(name, "albedo", str(albedo), "color", size, size, ("R", "G", "B"), meta))
    if normal or height:
        exr = directory / f"{name}_height.exr"
        _bake(MARBLE, exr, label="displacement", width=size, height=size, pixel_type="float")
    if normal:
        png = directory / f"{name}_normal.png"
        _normal_from_height(exr, png)
        maps.append(WrittenMap(name, "normal", str(png), "data", size, size, ("R", "G", "B"), meta))
    if height:
        maps.append(WrittenMap(name, "height", str(exr), "data", size, size, ("Y",),
                               {**meta, "matc:height_range": "normalized", "matc:height_min": "0.0",
                                "matc:height_max": "0.02"}))
    return TextureSet(name, tuple(maps))


def _gltf_maps(ts: TextureSet) -> TextureSet:
    """The maps glTF takes (no height: glTF has no displacement, and the height here is an EXR)."""
    return TextureSet(ts.material, tuple(m for m in ts.maps if m.map != "height"))


# --------------------------------------------------------------------------- the Khronos validator


def _validator_report(asset: Path) -> dict:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Khronos glTF validator (npm gltf-validator) needs it; "
                    ".ci/run installs both")
    assert (NODE_MODULES / "gltf-validator").is_dir(), (
        "gltf-validator is not installed in .ci/node_modules: run .ci/test's npm install step")
    r = subprocess.run([node, str(VALIDATE_JS), str(asset)], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "NODE_PATH": str(NODE_MODULES)})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _clean(report: dict) -> None:
    issues = report["issues"]
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), json.dumps(issues["messages"], indent=1)


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
@pytest.mark.node
@pytest.mark.slow
def test_khronos_validator_finds_no_error_and_no_warning(tmp_path, suffix):
    ts = _gltf_maps(_set(tmp_path / "maps"))
    asset = tmp_path / "pkg" / f"marble{suffix}"
    asset.parent.mkdir()
    write_package(Package("gltf", str(asset)), ts)
    report = _validator_report(asset)
    _clean(report)
    assert report["issues"]["numInfos"] == 0, report["issues"]["messages"]
    images = [r for r in report["info"]["resources"] if r["pointer"].startswith("/images/")]
    assert len(images) == 2 and all(r["image"]["width"] == 16 for r in images)     # both were read
    assert report["info"]["totalTriangleCount"] == 2


@pytest.mark.node
@pytest.mark.slow
def test_the_validator_sees_a_broken_asset(tmp_path):
    """The check can fail: an accessor whose min disagrees with its data is an error."""
    ts = _gltf_maps(_set(tmp_path))
    asset = tmp_path / "marble.gltf"
    write_package(Package("gltf", str(asset)), ts)
    doc = json.loads(asset.read_text())
    doc["accessors"][1]["min"] = [0.5, 0.0, 0.0]
    asset.write_text(json.dumps(doc))
    assert _validator_report(asset)["issues"]["numErrors"] > 0


@pytest.mark.node
@pytest.mark.slow
def test_without_a_normal_map_there_is_no_tangent_and_no_normal_texture(tmp_path):
    ts = _set(tmp_path, normal=False, height=False)
    asset = tmp_path / "marble.gltf"
    write_package(Package("gltf", str(asset)), ts)
    doc = json.loads(asset.read_text())
    assert "TANGENT" not in doc["meshes"][0]["primitives"][0]["attributes"]
    assert "normalTexture" not in doc["materials"][0]
    _clean(_validator_report(asset))


def _accessor(doc: dict, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    data = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
    dtype = {5126: np.float32, 5123: np.uint16}[acc["componentType"]]
    raw = data[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    return np.frombuffer(raw, dtype=dtype).reshape(acc["count"], width)


def _gltf_uv_at(doc: dict, point) -> np.ndarray:
    """TEXCOORD_0 where the quad's surface is at ``point`` (x, y), interpolated as a renderer does."""
    prim = doc["meshes"][0]["primitives"][0]
    pos = _accessor(doc, prim["attributes"]["POSITION"]).astype(np.float64)
    uv = _accessor(doc, prim["attributes"]["TEXCOORD_0"]).astype(np.float64)
    tris = _accessor(doc, prim["indices"]).reshape(-1, 3)
    for a, b, c in tris:
        m = np.column_stack([pos[b, :2] - pos[a, :2], pos[c, :2] - pos[a, :2]])
        s, t = np.linalg.solve(m, np.asarray(point) - pos[a, :2])
        if s >= -1e-9 and t >= -1e-9 and s + t <= 1 + 1e-9:
            return uv[a] + s * (uv[b] - uv[a]) + t * (uv[c] - uv[a])
    raise AssertionError(f"{point} is not on the quad")


def test_a_texel_baked_at_plane_uv_is_the_one_gltf_reads_there(tmp_path):
    """glTF's (0, 0) is the image's top-left: a bake of rgb = (u, v, 0) read
    through the asset's TEXCOORD_0 at the quad's point (u, v) gives (u, v)."""
    import OpenImageIO as oiio
    width, height = 8, 4
    src = tmp_path / "uvs.mat"
    src.write_text(UV_MATERIAL)
    albedo = tmp_path / "uvs_albedo.exr"
    _bake(str(src), albedo, width=width, height=height, pixel_type="float")
    png = tmp_path / "uvs_albedo.png"
    _write_rgb(png, oiio.ImageBuf(str(albedo)).get_pixels(oiio.FLOAT))     # linear: read back as written
    ts = TextureSet("uvs", (WrittenMap("uvs", "albedo", str(png), "color", width, height, ("R", "G", "B")),))
    asset = tmp_path / "uvs.gltf"
    write_package(Package("gltf", str(asset)), ts)
    doc = json.loads(asset.read_text())
    texels = oiio.ImageBuf(str(png)).get_pixels(oiio.FLOAT)
    for column in range(width):
        for row in range(height):
            u, v = (column + 0.5) / width, 1.0 - (row + 0.5) / height        # the bake plane's point
            s, t = _gltf_uv_at(doc, (u, v))
            read = texels[int(np.floor(t * height)), int(np.floor(s * width))]  # glTF: t runs down the image
            assert read[:2] == pytest.approx((u, v), abs=1 / 255), (u, v, s, t)
    assert {"POSITION", "NORMAL", "TEXCOORD_0"} <= set(doc["meshes"][0]["primitives"][0]["attributes"])


def test_tangent_frame_is_the_opengl_normal_maps(tmp_path):
    """TANGENT +U with w = +1: the bitangent N x T is +V, the green axis of an OpenGL normal map."""
    doc = json.loads(package_bytes(Package("gltf", str(tmp_path / "m.gltf")), _gltf_maps(_set(tmp_path))))
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    n, t = _accessor(doc, attrs["NORMAL"])[0], _accessor(doc, attrs["TANGENT"])[0]
    assert np.cross(n, t[:3]) * t[3] == pytest.approx([0, 1, 0])
    pos = _accessor(doc, attrs["POSITION"])
    assert doc["accessors"][attrs["POSITION"]]["min"] == pos.min(axis=0).tolist() == [0, 0, 0]


def test_samplers_repeat_only_a_tileable_set(tmp_path):
    plain = _gltf_maps(_set(tmp_path / "a"))
    tiled = _gltf_maps(_set(tmp_path / "b", meta={"matc:tileable": "1"}))
    said_not = _gltf_maps(_set(tmp_path / "c", meta={"matc:tileable": "0"}))
    wraps = []
    for ts in (plain, tiled, said_not):
        doc = json.loads(package_bytes(Package("gltf", str(tmp_path / "m.gltf")), ts))
        wraps.append((doc["samplers"][0]["wrapS"], doc["samplers"][0]["wrapT"]))
    assert wraps == [(33071, 33071), (10497, 10497), (33071, 33071)]


def test_material_asset_and_bytes(tmp_path):
    ts = _gltf_maps(_set(tmp_path))
    one = package_bytes(Package("gltf", str(tmp_path / "m.gltf")), ts)
    assert one == package_bytes(Package("gltf", str(tmp_path / "m.gltf")), ts)
    glb = Package("gltf", str(tmp_path / "m.glb"))
    assert package_bytes(glb, ts) == package_bytes(glb, ts)
    doc = json.loads(one)
    assert doc["asset"]["generator"] == f"matc {matc.__version__}"
    mat = doc["materials"][0]
    assert mat["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    assert mat["pbrMetallicRoughness"]["roughnessFactor"] == 1.0

    def uri(ref):
        return doc["images"][doc["textures"][ref["index"]]["source"]]["uri"]
    assert uri(mat["pbrMetallicRoughness"]["baseColorTexture"]) == "marble_albedo.png"
    assert uri(mat["normalTexture"]) == "marble_normal.png"


@pytest.mark.node
@pytest.mark.slow
def test_image_uris_are_relative_and_percent_encoded(tmp_path):
    ts = _gltf_maps(_set(tmp_path / "my maps", name="marble"))
    asset = tmp_path / "out" / "deep" / "marble.gltf"
    asset.parent.mkdir(parents=True)
    write_package(Package("gltf", str(asset)), ts)
    doc = json.loads(asset.read_text())
    assert [i["uri"] for i in doc["images"]] == ["../../my%20maps/marble_albedo.png",
                                                 "../../my%20maps/marble_normal.png"]
    _clean(_validator_report(asset))            # and the validator found the images there


# --------------------------------------------------------------------------- MaterialX


def _materialx():
    return pytest.importorskip("MaterialX", reason="the materialx package (the test extra) is not installed: "
                                                   "pip install -e '.[test]'")


def _validated(path: Path) -> tuple:
    mx = _materialx()
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(path))
    stdlib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), stdlib)
    doc.importLibrary(stdlib)
    return doc, doc.validate()


def test_materialx_document_validates_and_binds_the_maps(tmp_path):
    ts = _set(tmp_path / "maps")
    path = tmp_path / "pkg" / "marble.mtlx"
    path.parent.mkdir()
    write_package(Package("mtlx", str(path)), ts)
    doc, (ok, message) = _validated(path)
    assert ok, message
    material = doc.getNode("marble")
    assert material.getCategory() == "surfacematerial"
    surface = material.getInput("surfaceshader").getConnectedNode()
    assert surface.getCategory() == "standard_surface"
    albedo = surface.getInput("base_color").getConnectedNode()
    assert albedo.getInput("file").getValueString() == "../maps/marble_albedo.png"
    assert albedo.getInput("file").getColorSpace() == "srgb_texture"
    normalmap = surface.getInput("normal").getConnectedNode()
    assert normalmap.getCategory() == "normalmap"
    normal_image = normalmap.getInput("in").getConnectedNode()
    assert normal_image.getInput("file").getColorSpace() == ""        # data: no colour transform
    displacement = material.getInput("displacementshader").getConnectedNode()
    remap = displacement.getInput("displacement").getConnectedNode()
    assert remap.getInput("outhigh").getValue() == pytest.approx(0.02)
    assert remap.getInput("in").getConnectedNode().getInput("file").getValueString() == "../maps/marble_height.exr"
    assert path.read_bytes() == package_bytes(Package("mtlx", str(path)), ts)


def test_materialx_generates_a_shader_that_samples_every_map(tmp_path):
    """Beyond validate(): MaterialX's own GLSL generator compiles the material
    (every node has an implementation, every connection a type it takes)."""
    gen_shader = pytest.importorskip("MaterialX.PyMaterialXGenShader")
    gen_glsl = pytest.importorskip("MaterialX.PyMaterialXGenGlsl")
    mx = _materialx()
    path = tmp_path / "marble.mtlx"
    write_package(Package("mtlx", str(path)), _set(tmp_path))
    doc, (ok, message) = _validated(path)
    assert ok, message
    generator = gen_glsl.GlslShaderGenerator.create()
    context = gen_shader.GenContext(generator)
    context.registerSourceCodeSearchPath(mx.getDefaultDataSearchPath())
    shader = generator.generate("marble", doc.getNode("marble"), context)
    pixel = shader.getSourceCode(gen_shader.PIXEL_STAGE)
    assert all(f"marble_{m}_image" in pixel for m in ("albedo", "normal"))     # (GLSL does not displace)


def test_materialx_validate_can_fail(tmp_path):
    """The check can fail: a base_color fed a float image is a type mismatch."""
    ts = _set(tmp_path, normal=False, height=False)
    path = tmp_path / "m.mtlx"
    write_package(Package("mtlx", str(path)), ts)
    path.write_text(path.read_text().replace('type="color3" nodename', 'type="float" nodename'))
    assert not _validated(path)[1][0]


def test_materialx_linear_colour_maps_and_periodic_tileable_sets(tmp_path):
    exr = tmp_path / "lit.exr"
    _bake(MARBLE, exr, width=4, height=4)
    ts = TextureSet("1 odd-name", (WrittenMap("1 odd-name", "albedo", str(exr), "color", 4, 4, ("R", "G", "B"),
                                              {"matc:tileable": True}),))
    path = tmp_path / "m.mtlx"
    write_package(Package("mtlx", str(path)), ts)
    doc, (ok, message) = _validated(path)
    assert ok, message
    image = doc.getNode("_1_odd_name_albedo_image")
    assert image.getInput("file").getColorSpace() == "lin_rec709"
    assert image.getInput("uaddressmode").getValueString() == "periodic"


# --------------------------------------------------------------------------- refusals


def _refused(kind, path, ts, code):
    before = sorted(os.listdir(os.path.dirname(os.path.abspath(path)))) if os.path.isdir(
        os.path.dirname(os.path.abspath(path))) else None
    with pytest.raises(MatcError) as e:
        write_package(Package(kind, str(path)), ts)
    assert [d.code for d in e.value.diagnostics] == [code]
    if before is not None:
        assert sorted(os.listdir(os.path.dirname(os.path.abspath(path)))) == before     # nothing written
    return e.value.diagnostics[0].message


def test_refusals_leave_no_file(tmp_path):
    ts = _set(tmp_path)
    gl = _gltf_maps(ts)
    assert "must end in .gltf or .glb" in _refused("gltf", tmp_path / "m.json", gl, "E901")
    assert "must end in .mtlx" in _refused("mtlx", tmp_path / "m.xml", ts, "E901")
    assert "PNG or JPEG" in _refused("gltf", tmp_path / "m.gltf", ts, "E901")          # the height is EXR
    assert "albedo" in _refused("gltf", tmp_path / "m.gltf",
                                TextureSet("marble", tuple(m for m in gl.maps if m.map != "albedo")), "E901")
    directx = TextureSet("marble", tuple(
        WrittenMap(m.material, m.map, m.path, m.role, m.width, m.height, m.channels,
                   {"matc:normal_convention": "directx"} if m.map == "normal" else m.metadata) for m in gl.maps))
    assert "OpenGL (+Y)" in _refused("gltf", tmp_path / "m.gltf", directx, "E901")
    assert "OpenGL (+Y)" in _refused("mtlx", tmp_path / "m.mtlx", directx, "E901")
    assert "does not exist" in _refused("gltf", tmp_path / "no" / "m.gltf", gl, "E900")
    (tmp_path / "dir.gltf").mkdir()
    assert "directory" in _refused("gltf", tmp_path / "dir.gltf", gl, "E900")


def test_a_package_over_one_of_its_maps_or_an_input_is_refused_by_name(tmp_path):
    maps = {"albedo": str(tmp_path / "x.gltf")}          # does not exist yet: compared by name
    with pytest.raises(MatcError) as e:
        package_problems(Package("gltf", str(tmp_path / "sub" / ".." / "x.gltf")), maps)
    assert e.value.diagnostics[0].code == "E900" and "same file as" in e.value.diagnostics[0].message
    with pytest.raises(MatcError) as e:
        package_problems(Package("mtlx", str(tmp_path / "a.mtlx")), {"albedo": str(tmp_path / "a.png")},
                         inputs=[str(tmp_path / "a.mtlx")])
    assert "an input of this run" in e.value.diagnostics[0].message


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes to any directory")
def test_unwritable_directory(tmp_path):
    ts = _gltf_maps(_set(tmp_path / "maps"))
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert "not writable" in _refused("gltf", locked / "m.gltf", ts, "E900")
    finally:
        locked.chmod(0o700)


# --------------------------------------------------------------------------- an engine opens it


GOLD = str(ROOT / "matc" / "data" / "stdlib_materials" / "gold.mat")


@pytest.mark.slow
def test_blender_imports_a_package_and_renders_its_material(tmp_path):
    """bench/blender_gallery.py's scene (bench/blender_scene.py) on one material at a tiny size:
    Blender's own glTF importer reads the package and the sphere shows its base colour (gold's
    yellow, not the grey of a material that failed to come through), lit as matc's preview is (the
    key soft box and the ceiling upper left: brighter there than lower right), over matc's checker
    with its dark cell in the top left corner."""
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("Blender is not installed (bench/blender_gallery.py's renders need it; CI has none)")
    res = matc.bake_set(GOLD, str(tmp_path / "{material}_{map}.png"), maps=(),
                        settings=BakeSettings(width=16, height=16, samples=1, engine="numpy"),
                        packages={"gltf": str(tmp_path / "{material}.gltf")})
    assert res.exit_status() == 0, res.diagnostics
    r = subprocess.run([blender, "-b", "--factory-startup", "-noaudio", "--python",
                        str(ROOT / "bench" / "blender_scene.py"), "--", "--environment",
                        str(ROOT / "matc" / "data" / "environments" / "studio.exr"), "--size", "32", "--samples", "8",
                        str(tmp_path / "renders"), str(tmp_path / "gold.gltf")],
                       capture_output=True, text=True, timeout=600)
    render = tmp_path / "renders" / "gold.exr"
    if r.returncode != 0 and "No module named 'numpy'" in r.stdout + r.stderr:
        pytest.skip("Blender's glTF importer needs numpy (Debian: python3-numpy)")
    assert r.returncode == 0 and render.is_file(), (r.stdout + r.stderr)[-3000:]
    import OpenImageIO as oiio
    px = np.asarray(oiio.ImageBuf(str(render)).get_pixels(oiio.FLOAT))
    centre = px[14:18, 14:18, :3].reshape(-1, 3).mean(axis=0)
    assert centre[0] > 1.3 * centre[2] and centre[1] > 1.1 * centre[2], centre     # yellow: red, green over blue
    upper_left, lower_right = px[7:13, 7:13, :3].mean(), px[19:25, 19:25, :3].mean()
    assert upper_left > 1.5 * lower_right, (upper_left, lower_right)
    # 8 cells across, 4 pixels each: the middles of the first two cells of the top row (the pixel
    # filter blurs their edges), matc's checker's dark and light linear values (the render is linear
    # EXR, which the gallery tone-maps as matc's previews)
    dark, light = px[1:3, 1:3, :3].reshape(-1, 3).mean(axis=0), px[1:3, 5:7, :3].reshape(-1, 3).mean(axis=0)
    assert np.allclose(dark, 0.25, atol=0.01) and np.allclose(light, 0.60, atol=0.01), (dark, light)
