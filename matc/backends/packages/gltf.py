"""A glTF 2.0 asset of a texture set: one quad, the bake plane itself, carrying
the set as a metallic-roughness material.

The quad is the unit square at z = 0 with the bake plane's coordinates:
vertex (x, y, 0) is the plane's point (u, v) = (x, y), facing +Z (glTF's
viewer), so the square is seen as the bake sees it.  glTF's texture
coordinates start at the image's top-left corner and matc's bake rows start
at v = 1, so the image is kept as baked and TEXCOORD_0 = (u, 1 - v): a texel
baked at plane point (u, v) is the one glTF reads there.  TANGENT is +X (+U)
with w = +1, so the bitangent N x T is +Y (+V), the "up" of an OpenGL
normal map, which is what glTF's normalTexture is.

Material: baseColorTexture is the base_color map where the set has one
(the colour reflects or transmits), else the albedo (sRGB); normalTexture
the normal map (linear, +Y), where the set has one.  Metalness and
roughness are the orm map's B and G (matc.run.pbr derives them from the
fragments' lobe weights), transmission, ior and the specular colour
extensions (:func:`surface`); a map of one value is a factor.  A set
without them is a dielectric (metallicFactor 0) of roughnessFactor 1; no
fragment defines occlusion or emission, and a baked "reflection" map is
the environment's mirror image, which no glTF slot holds.  glTF has no displacement: a height map is not part of it.
Samplers repeat where the set is tileable and clamp to the edge otherwise
(a repeating sampler would blend an untileable texture's opposite edges at
the quad's border).

Maps baked to .ktx2 (Basis Universal UASTC, matc.imageio.ktx2: the albedo
sRGB, the normal map linear) are images of mimeType image/ktx2 that each
texture reaches through KHR_texture_basisu's "source", with no PNG
fallback: the extension is in extensionsUsed and extensionsRequired.

Bytes are deterministic: the buffer (204 bytes at most) is a base64 data URI
inside the .gltf, so the asset is one file, written whole or not at all; a
.glb holds the buffer and the images in its binary chunk.
"""
from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from matc.version import __version__
from matc.diagnostics import MatcError, diag
from matc.display import display_path
from matc.backends.packages.needs import (DEFAULT_IOR, IOR, KTX2_SUFFIX, Package, base_colour, constant,
                                          set_problems, tileable, uri_reference)

# glTF's enumerations (the specification's values).
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_SHORT = 5126, 5123
TRIANGLES = 4
LINEAR, LINEAR_MIPMAP_LINEAR = 9729, 9987
REPEAT, CLAMP_TO_EDGE = 10497, 33071

MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".ktx2": "image/ktx2"}
#: The extension a texture of a KTX2 image goes through (its "source" is the image; there is no core
#: fallback, so the extension is required as well as used).
BASISU = "KHR_texture_basisu"

#: The bake plane's corners (u, v), counter-clockwise seen from +Z.
CORNERS = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
TRIANGLE_INDICES = (0, 1, 2, 0, 2, 3)


def quad_attributes(with_tangent: bool) -> dict:
    """The quad's vertex attributes, name -> float32 array (4, n)."""
    uv = np.array(CORNERS, dtype=np.float32)
    attrs = {
        "POSITION": np.column_stack([uv, np.zeros(4, np.float32)]),
        "NORMAL": np.tile(np.array([0, 0, 1], np.float32), (4, 1)),
        "TEXCOORD_0": np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float32),
    }
    if with_tangent:
        attrs["TANGENT"] = np.tile(np.array([1, 0, 0, 1], np.float32), (4, 1))
    return attrs


_ACCESSOR_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


def _pad4(data: bytes, fill: bytes = b"\0") -> bytes:
    return data + fill * (-len(data) % 4)


class _Buffer:
    """The one buffer: its bytes, buffer views and accessors as they are added."""

    def __init__(self):
        self.data = bytearray()
        self.views: list = []
        self.accessors: list = []

    def view(self, data: bytes, target=None) -> int:
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.data += _pad4(data)
        self.views.append(view)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, component: int, target: int) -> int:
        rows = array.reshape(len(array), -1)
        self.accessors.append({
            "bufferView": self.view(array.tobytes(), target), "componentType": component,
            "count": len(rows), "type": _ACCESSOR_TYPE[rows.shape[1]],
            "min": [_number(x) for x in rows.min(axis=0)], "max": [_number(x) for x in rows.max(axis=0)],
        })
        return len(self.accessors) - 1


def _number(x):
    return int(x) if isinstance(x, np.integer) else float(x)


def _document(texture_set, package: Package, image_of) -> tuple[dict, _Buffer]:
    """The asset as JSON data and its buffer; ``image_of(buffer, map)`` gives the image object of a map."""
    set_problems(package, texture_set)
    normal = texture_set.get("normal")
    buf = _Buffer()
    primitive = {"indices": buf.accessor(np.array(TRIANGLE_INDICES, np.uint16), UNSIGNED_SHORT,
                                         ELEMENT_ARRAY_BUFFER),
                 "attributes": {name: buf.accessor(a, FLOAT, ARRAY_BUFFER)
                                for name, a in quad_attributes(normal is not None).items()},
                 "material": 0, "mode": TRIANGLES}
    images, textures = [], []

    def texture(m) -> dict:
        images.append(image_of(buf, m))
        ktx2 = Path(m.path).suffix.lower() == KTX2_SUFFIX
        source = {"extensions": {BASISU: {"source": len(images) - 1}}} if ktx2 else {"source": len(images) - 1}
        textures.append({"sampler": 0, **source})
        return {"index": len(textures) - 1}

    name = texture_set.material
    material, used = surface(texture_set, texture)
    if normal is not None:
        material["normalTexture"] = texture(normal)
    wrap = REPEAT if tileable(texture_set) else CLAMP_TO_EDGE
    basisu = any(BASISU in t.get("extensions", {}) for t in textures)
    used = sorted({*used, *([BASISU] if basisu else [])})
    doc = {
        "asset": {"version": "2.0", "generator": f"matc {__version__}"},
        **({"extensionsUsed": used} if used else {}),
        **({"extensionsRequired": [BASISU]} if basisu else {}),
        "scene": 0, "scenes": [{"name": name, "nodes": [0]}], "nodes": [{"name": name, "mesh": 0}],
        "meshes": [{"name": name, "primitives": [primitive]}], "materials": [material],
        "textures": textures, "images": images,
        "samplers": [{"magFilter": LINEAR, "minFilter": LINEAR_MIPMAP_LINEAR, "wrapS": wrap, "wrapT": wrap}],
    }
    return doc, buf


def surface(texture_set, texture) -> tuple[dict, list]:
    """The material's metallic-roughness surface and the extensions it uses:
    a map whose pixels are all one value is a factor, any other a texture
    (``texture(map)`` makes one).  The ORM map's G and B are glTF's
    roughness and metalness; KHR_materials_transmission takes the
    transmission map (R), KHR_materials_ior the index it records,
    KHR_materials_specular the specular colour where it is not white."""
    orm, t, spec = (texture_set.get(n) for n in ("orm", "transmission", "specular"))
    pbr = {"baseColorTexture": texture(base_colour(texture_set))}
    held = constant(orm, (1.0, 1.0, 0.0))
    if held is not None:
        pbr.update(metallicFactor=held[2], roughnessFactor=held[1])
    else:
        pbr.update(metallicRoughnessTexture=texture(orm), metallicFactor=1.0, roughnessFactor=1.0)
    material: dict = {"name": texture_set.material, "pbrMetallicRoughness": pbr}
    extensions: dict = {}
    if t is not None and constant(t) != (0.0,):
        extensions["KHR_materials_transmission"] = (
            {"transmissionFactor": t.constant[0]} if t.constant is not None else
            {"transmissionFactor": 1.0, "transmissionTexture": texture(t)})
        if IOR in t.metadata and float(t.metadata[IOR]) != DEFAULT_IOR:
            extensions["KHR_materials_ior"] = {"ior": float(t.metadata[IOR])}
    if spec is not None and constant(spec) != (1.0, 1.0, 1.0):
        extensions["KHR_materials_specular"] = (
            {"specularColorFactor": list(spec.constant)} if spec.constant is not None else
            {"specularColorTexture": texture(spec)})
    if extensions:
        material["extensions"] = extensions
    return material, sorted(extensions)


def _finish(doc: dict, buf: _Buffer, buffer: dict) -> dict:
    return {**doc, "buffers": [{**buffer, "byteLength": len(buf.data)}], "bufferViews": buf.views,
            "accessors": buf.accessors}


def gltf_asset(texture_set, package: Package) -> bytes:
    """The .gltf at ``package.path``: JSON, images by URI relative to it, the buffer a data URI."""
    def by_uri(buf, m):
        return {"name": m.map, "uri": uri_reference(m.path, package.path),
                "mimeType": MIME[Path(m.path).suffix.lower()]}
    doc, buf = _document(texture_set, package, by_uri)
    data_uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(buf.data)).decode("ascii")
    return (json.dumps(_finish(doc, buf, {"uri": data_uri}), indent=2) + "\n").encode("utf-8")


def glb_asset(texture_set, package: Package) -> bytes:
    """A .glb: the JSON and one binary chunk holding the buffer and every image."""
    def embedded(buf, m):
        try:
            data = Path(m.path).read_bytes()
        except OSError as e:
            raise MatcError([diag("E900", f"cannot read the {m.map} map {display_path(m.path)} to embed it: "
                                          f"{e.strerror or e}")]) from None
        return {"name": m.map, "bufferView": buf.view(data),
                "mimeType": MIME[Path(m.path).suffix.lower()]}
    doc, buf = _document(texture_set, package, embedded)
    chunk_json = _pad4(json.dumps(_finish(doc, buf, {}), separators=(",", ":")).encode("utf-8"), b" ")
    chunk_bin = _pad4(bytes(buf.data))
    chunks = (struct.pack("<I4s", len(chunk_json), b"JSON") + chunk_json
              + struct.pack("<I4s", len(chunk_bin), b"BIN\0") + chunk_bin)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks
