"""The ``function`` form: one material's output side behind one function of
plain arguments, ``vec3 matc_<material>(vec2 uv, vec3 position, vec3 normal,
vec3 eye, vec3 view, ...)``, which an engine's node graph can call without
knowing MatcSurface (and which --target hlsl/msl turn into a Unity Custom
Function or Unreal Custom node's include).  Geometry layers come from the
context's layer sources (map_u and map_v from uv, vertex from position, as
matc bake takes them); a layer without a source is one more argument."""
from __future__ import annotations

from matc.backends.glsl.literals import vec3_literal
from matc.backends.glsl.names import comment_text, layer_field, mangle

#: the arguments every wrapper takes, in order
FIXED_PARAMETERS = (
    ("uv", "vec2", "texture coordinates: the bake plane's (u, v); layers sourced from u and v read them"),
    ("position", "vec3", "surface position"),
    ("normal", "vec3", "unit shading normal of the side being shaded"),
    ("eye", "vec3", "unit vector from the point towards the viewer"),
    ("view", "vec3", "the shading normal in eye space, (0, 0, 1) facing the camera"),
)


def layer_expr(source, u: str, v: str, position: str, normal: str) -> str:
    """GLSL for a bake-context layer source (context.POINT_LAYERS or a
    constant), the point's u, v, position and normal given as expressions."""
    if isinstance(source, tuple):
        return vec3_literal(source * 3 if len(source) == 1 else source)
    return {"u": f"vec3({u})", "v": f"vec3({v})", "x": f"vec3({position}.x)", "y": f"vec3({position}.y)",
            "z": f"vec3({position}.z)", "position": position, "normal": normal}[source]


def wrapper_name(material: str, taken: str) -> str:
    """``matc_<material>``, unless that spells an identifier the code ``taken``
    already holds (a material named ``divide`` or ``light_count``): then the
    material part's hex form, which no plain name nor helper looks like."""
    name = f"matc_{mangle(material)}"
    if _holds_identifier(taken, name):
        name = "matc_0" + material.encode("utf-8").hex()
    return name


def _holds_identifier(text: str, name: str) -> bool:
    # str.find, not a \b regex: the text is a whole shader, the name a prefix of many of its words
    i = text.find(name)
    while i >= 0:
        end = i + len(name)
        if (i == 0 or not _word(text[i - 1])) and (end == len(text) or not _word(text[end])):
            return True
        i = text.find(name, i + 1)
    return False


def _word(ch: str) -> bool:
    return ch.isalnum() or ch == "_"


def wrapper(name: str, side_function: str, layers, context) -> tuple[str, list[dict]]:
    """(GLSL, parameters) of the wrapper calling ``side_function``."""
    params = [{"name": n, "type": t, "meaning": m} for n, t, m in FIXED_PARAMETERS]
    sets = []
    for layer in layers:
        field = layer_field(layer)
        source = context.layers.get(layer)
        if source is None:
            params.append({"name": field, "type": "vec3",
                           "meaning": f"geometry layer '{comment_text(layer)}' (a scalar layer in all three)"})
            sets.append(f"    s.{field} = {field};")
        else:
            sets.append(f"    s.{field} = {layer_expr(source, 'uv.x', 'uv.y', 'position', 'normal')};")
    args = ", ".join(f"{p['type']} {p['name']}" for p in params)
    body = "\n".join(["    MatcSurface s;", *(f"    s.{n} = {n};" for n, _, _ in FIXED_PARAMETERS[1:]), *sets,
                      f"    return {side_function}(s);"])
    return f"vec3 {name}({args})\n{{\n{body}\n}}\n", params
