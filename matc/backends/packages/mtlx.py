"""A MaterialX document of a texture set: image nodes feeding a
standard_surface, and a surfacematerial that binds it.

- albedo (or base_color): an ``image`` of type color3 into ``base_color`` (base 1), with
  colorspace ``srgb_texture`` where its file is sRGB-encoded (8- and 16-bit
  files) and ``lin_rec709`` where it is linear (EXR); the document's
  working colour space is lin_rec709.
- normal: an ``image`` of type vector3 (data: no colour space) through a
  ``normalmap`` node into ``normal``; MaterialX's tangent space is +Y up,
  the OpenGL convention.
- height: an ``image`` of type float into a ``displacement`` shader, through
  a ``remap`` back to the baked distances where the file was normalised
  (its recorded range), so the displacement is the material's own.

- base_color, metallic, roughness, specular, transmission (matc.run.pbr),
  where the set has them: base_color, metalness, specular_roughness,
  specular_color, transmission (and transmission_color, specular_IOR);
  a map of one value as that value; without them metalness 0 and
  specular_roughness 1, as in the glTF package.  MaterialX's
texture coordinates start at the bottom-left like the bake plane's, so the
images are read as baked.  Address modes are periodic where the set is
tileable and clamp otherwise.  File names are relative to the document.
"""
from __future__ import annotations

import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

from matc.version import __version__
from matc.backends.packages.needs import (DEFAULT_IOR, IOR, Package, base_colour, constant, height_span,
                                          relative_reference, set_problems, tileable)

MATERIALX_VERSION = "1.39"
LINEAR_SUFFIXES = (".exr",)


def node_name(text: str) -> str:
    """A valid MaterialX element name (letters, digits, underscores; not starting with a digit)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", text) or "_"
    return "_" + name if name[0].isdigit() else name


def _input(name: str, kind: str, *, value=None, node=None, **attrs) -> str:
    extra = "".join(f" {k}={quoteattr(str(v))}" for k, v in attrs.items())
    ref = f" nodename={quoteattr(node)}" if node is not None else f" value={quoteattr(str(value))}"
    return f'    <input name="{name}" type="{kind}"{ref}{extra} />'


def _element(tag: str, name: str, kind: str, inputs: list) -> list:
    return [f'  <{tag} name={quoteattr(name)} type="{kind}">', *inputs, f"  </{tag}>"]


def _number(x) -> str:
    return repr(float(x))


def _value(values) -> str:
    return ", ".join(_number(v) for v in values)


def _lobes(texture_set, image) -> list:
    """standard_surface's inputs of the set's physically based maps: a map
    whose pixels are all one value as that value, any other as an image
    (``image(map, type)`` makes one); without them a rough dielectric."""
    base = image(base_colour(texture_set), "color3")
    got = [_input("base_color", "color3", node=base)]
    for name, port, default in (("metallic", "metalness", (0.0,)), ("roughness", "specular_roughness", (1.0,)),
                                ("specular", "specular_color", None), ("transmission", "transmission", None)):
        m = texture_set.get(name)
        kind = "color3" if name == "specular" else "float"
        if m is None and default is None:
            continue
        held = constant(m, default)
        got.append(_input(port, kind, value=_value(held)) if held is not None else
                   _input(port, kind, node=image(m, kind)))
    t = texture_set.get("transmission")
    if t is not None:       # what is transmitted is tinted by the base colour, as glTF's transmission is
        got.append(_input("transmission_color", "color3", node=base))
        got.append(_input("specular_IOR", "float", value=_number(float(t.metadata.get(IOR, DEFAULT_IOR)))))
    return got


def mtlx_document(texture_set, package: Package) -> bytes:
    """The document at ``package.path`` (file names relative to it), as UTF-8 XML."""
    set_problems(package, texture_set)
    path = package.path
    base = node_name(texture_set.material)
    address = "periodic" if tileable(texture_set) else "clamp"
    lines: list = []

    def image(m, kind: str) -> str:
        name = f"{base}_{node_name(m.map)}_image"
        file_attrs = {}
        if m.role == "color":
            linear = Path(m.path).suffix.lower() in LINEAR_SUFFIXES
            file_attrs["colorspace"] = "lin_rec709" if linear else "srgb_texture"
        lines.extend(_element("image", name, kind, [
            _input("file", "filename", value=relative_reference(m.path, path), **file_attrs),
            _input("uaddressmode", "string", value=address), _input("vaddressmode", "string", value=address)]))
        return name

    surface = [_input("base", "float", value="1.0"), *_lobes(texture_set, image)]
    normal = texture_set.get("normal")
    if normal is not None:
        lines.extend(_element("normalmap", f"{base}_normalmap", "vector3",
                              [_input("in", "vector3", node=image(normal, "vector3"))]))
        surface.append(_input("normal", "vector3", node=f"{base}_normalmap"))
    lines.extend(_element("standard_surface", f"{base}_surface", "surfaceshader", surface))
    shaders = [_input("surfaceshader", "surfaceshader", node=f"{base}_surface")]
    height = texture_set.get("height")
    if height is not None:
        distance = image(height, "float")
        span = height_span(height.metadata)
        if span is not None:
            low, high = span
            lines.extend(_element("remap", f"{base}_height_distance", "float", [
                _input("in", "float", node=distance), _input("outlow", "float", value=_number(low)),
                _input("outhigh", "float", value=_number(high))]))
            distance = f"{base}_height_distance"
        lines.extend(_element("displacement", f"{base}_displacement", "displacementshader",
                              [_input("displacement", "float", node=distance)]))
        shaders.append(_input("displacementshader", "displacementshader", node=f"{base}_displacement"))
    lines.extend(_element("surfacematerial", base, "material", shaders))
    head = ['<?xml version="1.0" encoding="UTF-8"?>',
            f"<!-- written by matc {__version__} -->",
            f'<materialx version="{MATERIALX_VERSION}" colorspace="lin_rec709">']
    return ("\n".join([*head, *lines, "</materialx>"]) + "\n").encode("utf-8")

