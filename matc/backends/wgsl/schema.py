"""JSON Schema (draft 2020-12) of the WGSL interface JSON (``matc compile
--target wgsl --interface-out``), version forms.INTERFACE_VERSION: what an
engine binding matc's WGSL may rely on.  matc-compile(1), WGSL, says what
each key means; the GLSL interface's is matc.backends.glsl.INTERFACE_SCHEMA.
Every object is closed (additionalProperties false), so a key added to the
interface and not here fails the tests."""
from __future__ import annotations

from matc.backends.wgsl.forms import FORMS, INTERFACE_VERSION

_NAME = {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}
_COUNT = {"type": "integer", "minimum": 0}
_SIDE = {"enum": ["front", "back"]}
_LOCAL = {"type": "array", "items": {"type": "integer", "minimum": 1}, "minItems": 3, "maxItems": 3}


def _object(required: dict, optional: dict | None = None) -> dict:
    """A closed object: every key of ``required`` there, those of ``optional`` may be."""
    return {"type": "object", "required": list(required), "properties": {**required, **(optional or {})},
            "additionalProperties": False}


def _struct_member(types: list) -> dict:
    """A member of a struct laid out in the uniform address space (forms.struct_layout)."""
    return _object({"name": _NAME, "type": {"enum": types}, "wgsl_type": {"type": "string"},
                    "offset": _COUNT, "array": {"type": ["integer", "null"], "minimum": 1},
                    "stride": {"type": ["integer", "null"], "minimum": 16}},
                   {"member": _NAME, "meaning": {"type": "string"},
                    "value": {"type": ["number", "array", "null"]}})


_SCENE = _object({
    "group": {"const": 0}, "binding": {"const": 0}, "struct": {"const": "MatcScene"},
    "variable": {"const": "matc_scene"}, "size": {"type": "integer", "minimum": 16, "multipleOf": 16},
    "address_space": {"const": "storage, read"},
    # the first member is matc_exact's zero (forms.EXACT_ZERO), always there
    "members": {"type": "array", "minItems": 1, "prefixItems": [
        {"properties": {"name": {"const": "matc_exact_zero"}, "offset": {"const": 0}, "value": {"const": 0}}}],
        "items": _struct_member(["int", "uint", "vec3", "vec4"])},
    # pipeline-overridable constants an engine may set to members' values (forms._fixed)
    "overrides": {"type": "array", "items": _object({
        "name": {"enum": ["matc_fixed_env_kind", "matc_fixed_light_count"]},
        "member": {"enum": ["env_kind", "light_count"]}, "type": {"const": "i32"}, "default": {"const": -1}})},
})

_TEXTURE = _object({"name": _NAME, "group": {"const": 0}, "binding": {"type": "integer", "minimum": 0},
                    "type": {"const": "texture_2d<f32>"}, "sample_type": {"const": "unfilterable-float"},
                    "meaning": {"type": "string"}})

_FUNCTION = _object({"material": {"type": "string"}, "output": {"type": "string"}, "side": _SIDE, "name": _NAME,
                     "returns": {"const": "vec3<f32>"}, "same_as": {"anyOf": [_NAME, {"type": "null"}]}})

_FRAGMENT = _object({
    "inputs": {"type": "array", "items": _object({"name": _NAME, "type": {"const": "vec3<f32>"}, "member": _NAME,
                                                  "location": _COUNT})},
    "output": _object({"type": {"const": "vec4<f32>"}, "location": {"const": 0}}),
    "draws": {"type": "object", "minProperties": 1, "propertyNames": _SIDE, "additionalProperties": _NAME},
})

_POINTS = _object({
    "group": {"const": 1}, "local_size": _LOCAL, "function": _NAME,
    "points": _object({"binding": {"const": 0}, "stride_floats": _COUNT,
                       "layout": {"type": "array", "items": _object({"member": _NAME, "floats": {"const": 3}})}}),
    "values": _object({"binding": {"const": 1}, "floats_per_point": {"const": 3}}),
    "count": _object({"binding": {"const": 2}, "type": {"const": "vec4<u32>"}}),
})

_COMPUTE = _object({
    "group": {"const": 1}, "local_size": _LOCAL, "side": _SIDE, "function": _NAME,
    "image": _object({"name": {"const": "matc_image"}, "format": {"const": "rgba32float"}, "binding": {"const": 0},
                      "row0": {"const": "top"}}),
    "bake": _object({"binding": {"const": 1}, "struct": {"const": "MatcBake"},
                     "size": {"type": "integer", "minimum": 16, "multipleOf": 16},
                     "members": {"type": "array", "items": _struct_member(["vec3", "ivec2"])}}),
})

#: a complete shader's form names the key that describes its own resources
_FORM_KEYS = {"fragment": _FRAGMENT, "points": _POINTS, "compute": _COMPUTE}

INTERFACE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "matc WGSL interface",
    **_object({
        "matc_wgsl_interface": {"const": INTERFACE_VERSION},
        "form": {"enum": list(FORMS)},
        "alternative": {"enum": ["a", "b"]},
        "surface": _object({"struct": {"const": "MatcSurface"}, "members": {
            "type": "array", "minItems": 4,
            "items": _object({"name": _NAME, "type": {"const": "vec3<f32>"}, "meaning": {"type": "string"}})}}),
        "layers": {"type": "array", "items": _object({"layer": {"type": "string"}, "member": _NAME})},
        "scene": {"anyOf": [_SCENE, {"type": "null"}]},
        "textures": {"type": "array", "items": _TEXTURE},
        "functions": {"type": "array", "items": _FUNCTION},
    }, _FORM_KEYS),
    "allOf": [{"if": {"properties": {"form": {"const": form}}},
               "then": {"required": [form]},
               "else": {"not": {"required": [form]}}} for form in _FORM_KEYS],
}
