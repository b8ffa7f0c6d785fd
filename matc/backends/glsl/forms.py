"""The shader forms' scaffolding: ``functions`` (every output side, to
paste into an engine's shader), ``function`` (one side behind one function of
plain arguments, function_form), ``fragment`` (a complete fragment shader),
``compute`` (a complete compute shader baking one output side into an image)
and ``points`` (a compute shader over a buffer of surfaces); the documented
interface (``MatcSurface`` and the scene uniforms), also as JSON, and its
schema; each in the OpenGL dialect or the Vulkan one (vulkan).  See
matc-glsl(7)."""
from __future__ import annotations

import json
from typing import NamedTuple, Optional

from matc.backends.glsl import vulkan
from matc.backends.glsl.dialect import GLSL, VULKAN
from matc.backends.glsl.emit import side_functions, sides
from matc.backends.glsl.function_form import layer_expr, wrapper, wrapper_name
from matc.backends.glsl.literals import const_value
from matc.backends.glsl.names import comment_text, function_name, layer_field
from matc.backends.glsl.scene import Needs, usage_error
from matc.diagnostics import MatcError, diag
from matc.ir.context import bake_directions
from matc.ir.fragments import Program

VERSIONS = ("330", "450")
FORMS = ("functions", "function", "fragment", "compute", "points")
DIALECTS = ("opengl", "vulkan")
INTERFACE_VERSION = 1
#: compute shaders need GLSL 4.30 (glslang refuses them before 4.20 even with extensions)
COMPUTE_MIN_VERSION = 430
LOCAL_SIZE = (8, 8)



class GlslResult(NamedTuple):
    source: str
    interface: dict


#: MatcSurface's fixed members, always present (so an engine's binding code does
#: not change with the material), then one vec3 per geometry layer read.
SURFACE_MEMBERS = (
    ("position", "vec3", "surface position (the evaluator's points['position'])"),
    ("normal", "vec3", "unit shading normal of the side being shaded (flipped on back faces)"),
    ("eye", "vec3", "unit vector from the point towards the viewer"),
    ("view", "vec3", "the shading normal in eye space, (0, 0, 1) facing the camera: the view fragment"),
)


def _scene(context):
    """The context the uniforms' defaults come from (matc.ir.context, numpy-free)."""
    if context is None:
        from matc.ir.context import BakeContext
        context = BakeContext()
    return context


def _surface_members(needs: Needs) -> list[tuple[str, str, str]]:
    members = list(SURFACE_MEMBERS)
    for layer in needs.layers:
        members.append((layer_field(layer), "vec3",
                        f"geometry layer '{comment_text(layer)}' (XYZ as is; a scalar layer in all three)"))
    return members


def _precise_define(version: str) -> str:
    if int(version) >= 400:
        return "#ifndef MATC_PRECISE\n#define MATC_PRECISE precise\n#endif\n"
    # GLSL 3.30 has no 'precise' (and glslang rejects it from ARB_gpu_shader5 there):
    # see matc-glsl(7) on fused multiply-adds.
    return "#ifndef MATC_PRECISE\n#define MATC_PRECISE\n#endif\n"


def _chosen_sides(program: Program, form: str, material, output, side,
                  source_name=None) -> tuple[str, list[str]]:
    """(material, function names) of a complete shader: the asked side, or for
    the fragment form both sides of the output (whichever it links)."""
    have = [(m.name, label, sd, same) for m, label, sd, _, same in sides(program)
            if (material is None or m.name == material) and label == output]
    names = [n for n, _, sd, _ in have if sd == side or form == "fragment"]
    if not names:
        from matc.display import display
        # the input named: an empty file or one without the output is the input's trouble
        what = f"material '{material}'" if material else \
            f"{display(source_name)}: the program" if source_name else "the program"
        which = "a linked side" if form == "fragment" else f"a {side} side"
        raise usage_error(f"{what} has no {output!r} output with {which} to build a complete "
                     f"{form} shader from")
    mat = names[0]
    keep = []
    for n, label, sd, same in have:
        if n == mat and (sd == side or form == "fragment"):
            keep.append(function_name(n, label, sd))
            if same:
                keep.append(function_name(n, label, "front"))
    return mat, keep


def emit_glsl(program: Program, *, version: str = "450", form: str = "functions",
              material: Optional[str] = None, output: str = "color", side: str = "front",
              alternative: Optional[str] = None, source_name: Optional[str] = None,
              context=None, dialect: str = "opengl") -> GlslResult:
    """GLSL for ``program``.  ``form``: ``functions`` (every output side of every
    material), ``fragment`` (a complete fragment shader drawing ``material``'s
    ``output``, front and back faces chosen by gl_FrontFacing), ``compute`` (a
    complete compute shader baking ``material``'s ``output``/``side`` into an
    rgba32f image) or ``points`` (a compute shader over a buffer of surfaces);
    the last two need GLSL 4.30; ``function``: ``material``'s ``output``/``side``
    behind ``matc_<material>(uv, position, normal, eye, view, ...)``.
    ``dialect`` "vulkan": GLSL 4.50 for Vulkan (module vulkan).  ``material`` defaults to the first that has
    the output.  ``context`` (a matc.ir.context.BakeContext, default the default
    one) gives the uniforms' initial values, the compute form's layer sources
    and which path each alternative takes; ``alternative`` ("a" or "b")
    overrides its choice for every alternative.  Raises MatcError (E901) for
    requests that cannot be met, E700 for a layer the compute form's context
    lacks."""
    if version not in VERSIONS:
        raise usage_error(f"GLSL version {version} is not supported (use one of {', '.join(VERSIONS)})")
    if dialect not in DIALECTS:
        raise usage_error(f"GLSL dialect {dialect!r} is not one of {', '.join(DIALECTS)}")
    if dialect == "vulkan" and version != "450":
        raise usage_error(f"GLSL for Vulkan is GLSL 450 (--glsl-version {version} is OpenGL's)")
    if form not in FORMS:
        raise usage_error(f"GLSL form {form!r} is not one of {', '.join(FORMS)}")
    if form in ("compute", "points") and int(version) < COMPUTE_MIN_VERSION:
        raise usage_error(f"compute shaders need GLSL {COMPUTE_MIN_VERSION} or later; use "
                     f"--glsl-version 450, or --glsl-form fragment with {version}")
    program, context, keep = prepare(program, form, material, output, side, alternative, context, source_name)
    lang = VULKAN if dialect == "vulkan" else GLSL
    functions, needs = side_functions(program, context, keep, lang)
    if lang.exact:
        needs.helper("classify")        # matc_exact: the compute form's plane and the helpers use it
    return _assemble(version, form, functions, needs, (output, side, dialect), source_name, context)


def prepare(program: Program, form: str, material, output, side, alternative, context, source_name=None):
    """What every shading language checks and chooses alike: (the program
    reduced to the material a complete shader draws, the context with the
    alternative applied, the function names to emit or None for all)."""
    if side not in ("front", "back"):
        raise usage_error(f"side {side!r} is neither front nor back")
    if alternative not in (None, "a", "b"):
        raise usage_error(f"alternative {alternative!r} is neither a nor b")
    names = [m.name for m in program.materials]
    if material is not None and material not in names:
        raise usage_error(f"no material '{material}' (have: {', '.join(names) or 'none'})")
    context = _scene(context)
    if alternative is not None:
        context = context.replace(alternative=alternative)
    keep = None
    if form != "functions":
        target, keep = _chosen_sides(program, form, material, output, side, source_name)
        # The first material of that name: a JSON or byte-stream input may hold
        # several of one name, and a complete shader draws one.
        program = Program(tuple(m for m in program.materials if m.name == target)[:1], program.source)
    return program, context, keep


# --------------------------------------------------------------------------- assembly

_FRAG_OUT = "matc_frag_color"
_IMAGE = "matc_image"


def _struct(members) -> str:
    width = max(len(f"    {t} {n};") for n, t, _ in members)
    lines = [f"    {t} {n};".ljust(width) + f"  // {what}" for n, t, what in members]
    return "struct MatcSurface\n{\n" + "\n".join(lines) + "\n};\n"


def _fragment_main(version, members, functions, output):
    loc = int(version) >= 410       # explicit input locations: GLSL 4.10 (separate shader objects)
    decls, inputs, assigns = [], [], []
    for k, (n, t, _) in enumerate(members):
        var = f"matc_in_{n}"
        decls.append((f"layout(location = {k}) " if loc else "") + f"in {t} {var};")
        inputs.append({"name": var, "type": t, "member": n, "location": k if loc else None})
        if n in ("normal", "view"):
            # the side being shaded: a back face is shaded with the flipped normal
            assigns.append(f"    s.{n} = gl_FrontFacing ? {var} : -{var};")
        else:
            assigns.append(f"    s.{n} = {var};")
    by_side = {sf.side: sf.name for sf, _ in functions if sf.label == output}
    body = ["void main()", "{", "    MatcSurface s;", *assigns]
    def draw(side):
        return f"{_FRAG_OUT} = vec4({by_side[side]}(s), 1.0);"
    if len(by_side) == 2:
        body += ["    if (gl_FrontFacing)", f"        {draw('front')}", "    else", f"        {draw('back')}"]
    else:
        (side,) = by_side
        body += [f"    if ({'!' if side == 'front' else ''}gl_FrontFacing)",
                 "        discard;   // the side the output does not link is invisible",
                 f"    {draw(side)}"]
    body.append("}")
    src = "\n".join(decls) + f"\nlayout(location = 0) out vec4 {_FRAG_OUT};\n\n" + "\n".join(body) + "\n"
    info = {"inputs": inputs, "output": {"name": _FRAG_OUT, "type": "vec4", "location": 0},
            "draws": by_side}
    return src, info


def _points_main(members, functions, vk: bool):
    """Compute shader over a buffer of surfaces: the evaluator's contract (values
    at given points), used by matc.engines.gl_compute and usable by any engine."""
    floats = [(n, 3 if t == "vec3" else 1) for n, t, _ in members]
    stride = sum(k for _, k in floats)
    reads, off = [], 0
    for n, k in floats:
        if k == 3:
            reads.append(f"    s.{n} = vec3(matc_points[b + {off}], matc_points[b + {off + 1}], "
                         f"matc_points[b + {off + 2}]);")
        else:
            reads.append(f"    s.{n} = matc_points[b + {off}];")
        off += k
    (sf, _), = functions
    count, pushed = "uniform uint matc_count;\n", None
    if vk:
        count, pushed = vulkan.push_constants("MatcCount", [("matc_count", "uint")])
    buffers = [vulkan.buffer_binding(k) if vk else f"layout(std430, binding = {k})" for k in (0, 1)]
    # no writeonly in Vulkan: naga (wgpu's SPIR-V reader) refuses it on a storage buffer
    access = "" if vk else "writeonly "
    src = f"""layout(local_size_x = 64) in;
{buffers[0]} readonly buffer MatcPoints {{ float matc_points[]; }};
{buffers[1]} {access}buffer MatcValues {{ float matc_values[]; }};
{count}
void main()
{{
    uint i = gl_GlobalInvocationID.x;
    if (i >= matc_count)
        return;
    uint b = i * {stride}u;
    MatcSurface s;
{chr(10).join(reads)}
    vec3 v = {sf.name}(s);
    matc_values[3u * i] = v.x;
    matc_values[3u * i + 1u] = v.y;
    matc_values[3u * i + 2u] = v.z;
}}
"""
    info = {"local_size": [64, 1, 1], "points": {"binding": 0, "stride_floats": stride,
                                                  "layout": [{"member": n, "floats": k} for n, k in floats]},
            "values": {"binding": 1, "floats_per_point": 3}, "count_uniform": "matc_count",
            "function": sf.name}
    if vk:
        info["push_constants"] = pushed
    return src, info


def _pinned(text: str, vk: bool) -> str:
    """``text`` (an operation on a literal) as the Vulkan dialect pins it (dialect.pins)."""
    return f"{VULKAN.exact}({text})" if vk else f"({text})"


def _compute_main(members, functions, needs, context, side, vk: bool):
    """Compute shader baking one side into an image over the bake plane of
    evaluate.plane_points (pixel (x, y) of W x H: u = (x + 0.5)/W, v = 1 - (y +
    0.5)/H, position (u, v, 0)), one sample per pixel; layers come from the
    context's layer sources, normal, eye and view are uniforms."""
    (sf, _), = functions
    sets = []
    for layer, src in layer_sources(needs, context):
        sets.append(f"    s.{layer_field(layer)} = {layer_expr(src, 'u', 'v', 's.position', 's.normal')};")
    normal, eye, view = bake_directions(context, side)
    lx, ly = LOCAL_SIZE
    uniforms = [("matc_bake_normal", normal), ("matc_bake_eye", eye), ("matc_bake_view", view)]
    decls = "".join(f"uniform vec3 {n} = {const_value('vec3', v)};\n" for n, v in uniforms)
    pushed = None
    if vk:      # no initialisers in Vulkan: the values are the interface's
        decls, pushed = vulkan.push_constants("MatcBake", [(n, "vec3") for n, _ in uniforms])
    image = vulkan.image_binding() if vk else "layout(rgba32f, binding = 0)"
    src = f"""layout(local_size_x = {lx}, local_size_y = {ly}) in;
{image} uniform writeonly image2D {_IMAGE};
{decls}
// The bake plane of evaluate.plane_points; row 0 of the image is the top (v near 1).
MatcSurface matc_bake_surface(ivec2 p, ivec2 size)
{{
    MATC_PRECISE float u = {_pinned("float(p.x) + 0.5", vk)} / float(size.x);
    MATC_PRECISE float v = {_pinned("float(size.y - p.y) - 0.5", vk)} / float(size.y);
    MatcSurface s;
    s.position = vec3(u, v, 0.0);
    s.normal = matc_bake_normal;
    s.eye = matc_bake_eye;
    s.view = matc_bake_view;
{chr(10).join(sets)}
    return s;
}}

void main()
{{
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize({_IMAGE});
    if (p.x >= size.x || p.y >= size.y)
        return;
    imageStore({_IMAGE}, p, vec4({sf.name}(matc_bake_surface(p, size)), 1.0));
}}
"""
    info = {"local_size": [lx, ly, 1], "image": {"name": _IMAGE, "format": "rgba32f", "binding": 0,
                                                  "row0": "top"},
            "uniforms": [{"name": n, "type": "vec3", "value": list(v)} for n, v in uniforms],
            "side": side, "function": sf.name}
    if vk:
        info["push_constants"] = pushed
    return src, info


def _header(version, form, dialect, source_name) -> list[str]:
    from matc.version import __version__
    parts = []
    if form not in ("functions", "function"):
        parts.append(f"#version {version} core\n")
    # Only the base name, as printable ASCII: the header does not depend on where
    # the input lies, and no file name can break the comment or the shader.
    base = comment_text(source_name.replace("\\", "/").rsplit("/", 1)[-1]) if source_name else ""
    src_note = f" from {base}" if base else ""
    target = "glsl-vulkan" if dialect == "vulkan" else "glsl"
    flavour = ", Vulkan" if dialect == "vulkan" else ""
    parts.append(f"// Generated by matc {__version__}{src_note}: GLSL {version} core{flavour}, form {form}.\n"
                 f"// Interface: matc-glsl(7); as JSON: matc compile --target {target} --interface-out.\n")
    parts.append(_precise_define(version))
    return parts


def _uniforms(needs, dialect) -> tuple[str, Optional[dict]]:
    if dialect == "vulkan":
        return vulkan.scene_declarations(needs.uniforms)
    return "".join(u["declaration"] + "\n" for u in needs.uniforms.values()), None


def _interface(version, form, members, needs, functions, context) -> dict:
    return {
        "matc_glsl_interface": INTERFACE_VERSION,
        "glsl_version": f"{version} core",
        "form": form,
        "alternative": context.alternative,
        "precise_macro": "MATC_PRECISE",
        "surface": {"struct": "MatcSurface",
                    "members": [{"name": n, "type": t, "meaning": w} for n, t, w in members]},
        "layers": [{"layer": layer, "member": layer_field(layer)} for layer in needs.layers],
        "uniforms": [{k: v for k, v in u.items() if k != "declaration"} for u in needs.uniforms.values()],
        "functions": [{"material": sf.material, "output": sf.label, "side": sf.side, "name": sf.name,
                       "returns": "vec3", "same_as": sf.same_as} for sf, _ in functions],
    }


def _assemble(version, form, functions, needs, request, source_name, context) -> GlslResult:
    output, side, dialect = request
    vk = dialect == "vulkan"
    members = _surface_members(needs)
    parts = _header(version, form, dialect, source_name)
    parts.append(_struct(members))
    uniforms, vk_info = _uniforms(needs, dialect)
    if uniforms:
        parts.append(uniforms)
    for name, helper in needs.library().items():     # fixed order: deterministic output
        if name in needs.helpers:
            parts.append(helper.code)
    for sf, code in functions:
        parts.append(code)
    interface = _interface(version, form, members, needs, functions, context)
    if vk_info is not None:
        interface["vulkan"] = vk_info
    chosen = [(sf, c) for sf, c in functions if sf.side == side]
    if form == "fragment":
        src, info = _fragment_main(version, members, functions, output)
    elif form == "points":
        src, info = _points_main(members, chosen, vk)
    elif form == "compute":
        src, info = _compute_main(members, chosen, needs, context, side, vk)
    elif form == "function":
        (sf, _), = chosen
        name = wrapper_name(sf.material, "\n".join(parts))
        src, params = wrapper(name, sf.name, needs.layers, context)
        info = {"name": name, "material": sf.material, "output": sf.label, "side": sf.side,
                "returns": "vec3", "parameters": params, "calls": sf.name}
    else:
        return GlslResult("\n".join(parts), interface)
    parts.append(src)
    interface[form] = info
    return GlslResult("\n".join(parts), interface)


#: JSON Schema (draft 2020-12) of the interface JSON, version INTERFACE_VERSION;
#: matc-glsl(7) says what each key means.
_NAME = {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}
_COUNT = {"type": "integer", "minimum": 0}
#: the Vulkan dialect's resources (module vulkan), closed: a key added there and not here fails the tests
_VULKAN = {"type": "object", "required": ["scene_block", "samplers", "exact_zero"], "additionalProperties": False,
           "properties": {
    "scene_block": {"anyOf": [{"type": "null"}, {
        "type": "object", "required": ["name", "set", "binding", "layout", "size", "members"],
        "additionalProperties": False, "properties": {
            "name": {"const": vulkan.SCENE_BLOCK}, "set": {"const": vulkan.SCENE_SET},
            "binding": {"const": vulkan.SCENE_BINDING}, "layout": {"const": "std140"},
            "size": {"type": "integer", "minimum": 16, "multipleOf": 16},
            "members": {"type": "array", "minItems": 1, "items": {
                "type": "object", "required": ["name", "type", "array", "offset", "stride"],
                "additionalProperties": False, "properties": {
                    "name": _NAME, "type": {"enum": ["int", "uint", "vec3", "vec4"]}, "offset": _COUNT,
                    "array": {"type": ["integer", "null"], "minimum": 1},
                    "stride": {"type": ["integer", "null"], "minimum": 16}}}}}}]},
    # a sampled image without a sampler (texture2D): naga, wgpu's SPIR-V reader, takes no combined one
    "samplers": {"type": "array", "items": {
        "type": "object", "required": ["name", "set", "binding", "type"], "additionalProperties": False,
        "properties": {"name": _NAME, "set": {"const": vulkan.SCENE_SET},
                       "binding": {"type": "integer", "minimum": vulkan.SCENE_BINDING + 1},
                       "type": {"const": "texture2D"}}}},
    # matc_exact's zero (vulkan.exact_zero): the engine binds a buffer holding 0 there
    "exact_zero": {
        "type": "object", "additionalProperties": False,
        "required": ["name", "set", "binding", "layout", "access", "size", "member", "type", "offset", "value"],
        "properties": {"name": {"const": vulkan.EXACT_BLOCK}, "set": {"const": vulkan.SCENE_SET},
                       "binding": {"type": "integer", "minimum": vulkan.SCENE_BINDING + 1},
                       "layout": {"const": "std430"}, "access": {"const": "readonly"}, "size": {"const": 4},
                       "member": {"const": vulkan.EXACT_ZERO}, "type": {"const": "uint"}, "offset": {"const": 0},
                       "value": {"const": 0}}},
}}
INTERFACE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "matc GLSL interface",
    "type": "object",
    "required": ["matc_glsl_interface", "glsl_version", "form", "alternative", "precise_macro",
                 "surface", "layers", "uniforms", "functions"],
    "properties": {
        "matc_glsl_interface": {"const": INTERFACE_VERSION},
        "glsl_version": {"enum": [f"{v} core" for v in VERSIONS]},
        "form": {"enum": list(FORMS)},
        "alternative": {"enum": ["a", "b"]},
        "precise_macro": {"const": "MATC_PRECISE"},
        "surface": {"type": "object", "required": ["struct", "members"], "properties": {
            "struct": {"const": "MatcSurface"},
            "members": {"type": "array", "minItems": 4, "items": {
                "type": "object", "required": ["name", "type", "meaning"],
                "properties": {"name": _NAME, "type": {"enum": ["vec3"]}, "meaning": {"type": "string"}}}}}},
        "layers": {"type": "array", "items": {"type": "object", "required": ["layer", "member"],
                                              "properties": {"layer": {"type": "string"}, "member": _NAME}}},
        "uniforms": {"type": "array", "items": {
            "type": "object", "required": ["name", "type", "array", "meaning", "value"],
            "properties": {"name": _NAME, "type": {"enum": ["int", "vec3", "vec4", "sampler2D"]},
                           "array": {"type": ["integer", "null"]}, "meaning": {"type": "string"},
                           "value": {"type": ["integer", "array", "null"]}}}},
        "functions": {"type": "array", "items": {
            "type": "object", "required": ["material", "output", "side", "name", "returns", "same_as"],
            "properties": {"material": {"type": "string"}, "output": {"type": "string"},
                           "side": {"enum": ["front", "back"]}, "name": _NAME, "returns": {"const": "vec3"},
                           "same_as": {"anyOf": [_NAME, {"type": "null"}]}}}},
        "fragment": {"type": "object", "required": ["inputs", "output", "draws"]},
        "compute": {"type": "object", "required": ["local_size", "image", "uniforms", "side", "function"]},
        "points": {"type": "object", "required": ["local_size", "points", "values", "count_uniform",
                                                  "function"]},
        "function": {"type": "object", "required": ["name", "material", "output", "side", "returns",
                                                    "parameters", "calls"]},
        "vulkan": _VULKAN,
    },
    "additionalProperties": False,
}

def layer_sources(needs, context) -> list:
    """(layer, its source in ``context``) for each geometry layer a baking
    shader reads; E700 for one the context lacks (every shading language's
    compute form)."""
    out = []
    for layer in needs.layers:
        src = context.layers.get(layer)
        if src is None:
            raise MatcError([diag("E700", f"the material reads geometry layer '{layer}', which the bake "
                                          f"context lacks; give it a source in a scene file (--scene), "
                                          f"e.g. \"layers\": {{\"{layer}\": \"u\"}}")])
        out.append((layer, src))
    return out


def interface_json(result) -> str:
    from matc.display import json_safe
    return json_safe(json.dumps(result.interface, indent=2, sort_keys=False)) + "\n"
