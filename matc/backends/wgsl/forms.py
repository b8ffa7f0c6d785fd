"""WGSL's shader forms: the GLSL back-end's four (``functions``, ``fragment``,
``compute``, ``points``; matc.backends.glsl.forms) printed from the same
recording by the WGSL dialect, with WebGPU's resource model: the scene's
uniforms are the members of one struct, ``MatcScene``, in a read-only
storage buffer at group 0 binding 0 (its byte layout in the interface, as
WGSL lays out uniform buffers), bitmaps are ``texture_2d<f32>``
at the bindings after it, and a complete shader's own resources are in group
1.  See matc-compile(1), WGSL."""
from __future__ import annotations

from typing import NamedTuple, Optional

from matc.backends.glsl.emit import side_functions
from matc.backends.glsl.forms import FORMS, LOCAL_SIZE, SURFACE_MEMBERS, interface_json, layer_sources, prepare
from matc.backends.glsl.names import comment_text, layer_field
from matc.backends.glsl.scene import Needs
from matc.backends.wgsl.dialect import FIXED, SCENE, WGSL, scene_member, wgsl_literal
from matc.diagnostics import MatcError, diag
from matc.ir.context import bake_directions
from matc.ir.fragments import Program

INTERFACE_VERSION = 1
POINTS_LOCAL = 64
SCENE_GROUP, FORM_GROUP = 0, 1

#: a uniform's GLSL type -> (WGSL type, alignment, size) in the uniform address space
_UNIFORM_TYPES = {"int": ("i32", 4, 4), "uint": ("u32", 4, 4), "vec3": ("vec3<f32>", 16, 12), "vec4": ("vec4<f32>", 16, 16),
                  "ivec2": ("vec2<i32>", 8, 8)}


#: the scene struct's first member, always there: matc_exact's opaque zero (the dialect's arithmetic)
EXACT_ZERO = {"name": "matc_exact_zero", "type": "uint", "array": None, "value": 0,
              "meaning": "always 0: matc_exact adds it to results' bits so that no compiler rewrites across them"}


class WgslResult(NamedTuple):
    source: str
    interface: dict


def _function(name: str, body: str) -> str:
    return f"fn {name}(s: MatcSurface) -> vec3<f32>\n{{\n{body}\n}}\n"


def emit_wgsl(program: Program, *, form: str = "functions", material: Optional[str] = None,
              output: str = "color", side: str = "front", alternative: Optional[str] = None,
              source_name: Optional[str] = None, context=None) -> WgslResult:
    """WGSL for ``program``: emit_glsl's forms and arguments (without a
    version), the same recording printed by the WGSL dialect.  Raises
    MatcError (E901) for requests that cannot be met, E700 for a layer the
    compute form's context lacks."""
    if form not in FORMS:
        raise MatcError([diag("E901", f"WGSL form {form!r} is not one of {', '.join(FORMS)}")])
    program, context, keep = prepare(program, form, material, output, side, alternative, context, source_name)
    functions, needs = side_functions(program, context, keep, WGSL, _function)
    return _assemble(form, functions, needs, output, side, source_name, context)


def struct_layout(members) -> tuple[list[dict], int]:
    """WGSL's uniform-buffer layout of (name, GLSL type, array length or 0)
    members: each with its offset, stride and WGSL type; and the struct's size."""
    out, offset = [], 0
    for name, gtype, array in members:
        wtype, align, size = _UNIFORM_TYPES[gtype]
        stride = 0
        if array:
            stride = -(-size // 16) * 16      # array elements in a uniform buffer: 16-byte aligned
            align, size, wtype = 16, stride * array, f"array<{wtype}, {array}>"
        offset = -(-offset // align) * align
        out.append({"name": name, "type": gtype, "wgsl_type": wtype, "offset": offset, "array": array or None,
                    "stride": stride or None})
        offset += size
    return out, max(16, -(-offset // 16) * 16)


def _struct(name: str, rows) -> str:
    """``struct name`` of (member, type, comment) rows."""
    width = max(len(f"    {n}: {t},") for n, t, _ in rows)
    lines = [f"    {n}: {t},".ljust(width) + (f"  // {c}" if c else "") for n, t, c in rows]
    return f"struct {name}\n{{\n" + "\n".join(lines) + "\n}\n"


def _surface_members(needs: Needs) -> list[tuple[str, str, str]]:
    members = list(SURFACE_MEMBERS)
    for layer in needs.layers:
        members.append((layer_field(layer), "vec3",
                        f"geometry layer '{comment_text(layer)}' (XYZ as is; a scalar layer in all three)"))
    return members


def _fixed(name: str) -> tuple[str, dict]:
    """(WGSL, interface entry) of the override that may fix the scene member
    of uniform ``name`` and the function the text reads it through.  The
    wgpu engine sets it to the scene's value when it makes the pipeline:
    lavapipe runs every branch of an if (it masks SIMD lanes rather than
    branching), so a constant drops the environments the scene does not use
    and unrolls the light loop (2048x2048 bench material: ~0.75x the
    dispatch's CPU time).  -1, the default, reads the scene."""
    member, override = scene_member(name), FIXED[name]
    text = (f"override {override}: i32 = -1;   // >= 0: {SCENE}.{member}, fixed when the pipeline is made\n"
            f"fn matc_{member}() -> i32\n{{\n"
            f"    return select({SCENE}.{member}, {override}, {override} >= 0);\n}}\n")
    return text, {"name": override, "member": member, "type": "i32", "default": -1}


def _resources(needs: Needs) -> tuple[str, dict, list]:
    """The scene struct, its binding and the textures' bindings: (WGSL, the
    interface's scene entry or None, its texture entries)."""
    values = [EXACT_ZERO] + [u for u in needs.uniforms.values() if u["type"] != "sampler2D"]
    textures = [u for u in needs.uniforms.values() if u["type"] == "sampler2D"]
    parts, scene = [], None
    binding = 0
    if values:
        layout, size = struct_layout([(u["name"], u["type"], u["array"] or 0) for u in values])
        for entry, u in zip(layout, values):
            entry.update(member=scene_member(u["name"]), meaning=u["meaning"], value=u["value"])
        parts.append(_struct("MatcScene", [(e["member"], e["wgsl_type"], comment_text(e["meaning"][:90]))
                                           for e in layout]))
        # A read-only storage buffer, not a uniform one: lavapipe inlines the values of
        # uniform buffers into the shader it compiles, and then sees through matc_exact.
        parts.append(f"@group({SCENE_GROUP}) @binding(0) var<storage, read> {SCENE}: MatcScene;\n")
        overrides = [_fixed(u["name"]) for u in values if u["name"] in FIXED]
        parts.extend(text for text, _ in overrides)
        scene = {"group": SCENE_GROUP, "binding": 0, "struct": "MatcScene", "variable": SCENE, "size": size,
                 "address_space": "storage, read", "members": layout, "overrides": [o for _, o in overrides]}
        binding = 1
    tex = []
    for k, u in enumerate(textures):
        parts.append(f"@group({SCENE_GROUP}) @binding({binding + k}) var {u['name']}: texture_2d<f32>;   "
                     f"// {comment_text(u['meaning'][:100])}\n")
        tex.append({"name": u["name"], "group": SCENE_GROUP, "binding": binding + k, "type": "texture_2d<f32>",
                    "sample_type": "unfilterable-float", "meaning": u["meaning"]})
    return "".join(parts), scene, tex


def _assemble(form, functions, needs, output, side, source_name, context) -> WgslResult:
    from matc.backends.wgsl.library import ALWAYS, helpers
    from matc.version import __version__
    for name in ALWAYS:
        needs.helper(name)
    members = _surface_members(needs)
    base = comment_text(source_name.replace("\\", "/").rsplit("/", 1)[-1]) if source_name else ""
    parts = [f"// Generated by matc {__version__}{f' from {base}' if base else ''}: WGSL, form {form}.\n"
             "// Interface: matc-compile(1), WGSL; as JSON: matc compile --target wgsl --interface-out.\n"]
    parts.append(_struct("MatcSurface", [(n, "vec3<f32>", w) for n, t, w in members]))
    resources, scene, textures = _resources(needs)
    if resources:
        parts.append(resources)
    for name, helper in helpers().items():     # fixed order: deterministic output
        if name in needs.helpers:
            parts.append(helper.code)
    parts.extend(code for _, code in functions)
    interface = {
        "matc_wgsl_interface": INTERFACE_VERSION, "form": form, "alternative": context.alternative,
        "surface": {"struct": "MatcSurface",
                    "members": [{"name": n, "type": "vec3<f32>", "meaning": w} for n, t, w in members]},
        "layers": [{"layer": layer, "member": layer_field(layer)} for layer in needs.layers],
        "scene": scene, "textures": textures,
        "functions": [{"material": sf.material, "output": sf.label, "side": sf.side, "name": sf.name,
                       "returns": "vec3<f32>", "same_as": sf.same_as} for sf, _ in functions],
    }
    chosen = [(sf, c) for sf, c in functions if sf.side == side]
    if form == "fragment":
        src, interface["fragment"] = _fragment_main(members, functions, output)
    elif form == "points":
        src, interface["points"] = _points_main(members, chosen)
    elif form == "compute":
        src, interface["compute"] = _compute_main(chosen, needs, context, side)
    else:
        src = ""
    if src:
        parts.append(src)
    return WgslResult("\n".join(parts), interface)


def _fragment_main(members, functions, output):
    params = ["@builtin(front_facing) matc_front: bool"]
    inputs, assigns = [], []
    for k, (n, t, _) in enumerate(members):
        var = f"matc_in_{n}"
        params.append(f"@location({k}) {var}: vec3<f32>")
        inputs.append({"name": var, "type": "vec3<f32>", "member": n, "location": k})
        flip = n in ("normal", "view")      # a back face is shaded with the flipped normal
        assigns.append(f"    s.{n} = {f'select(-{var}, {var}, matc_front)' if flip else var};")
    by_side = {sf.side: sf.name for sf, _ in functions if sf.label == output}
    body = [f"@fragment\nfn main({', '.join(params)}) -> @location(0) vec4<f32>", "{",
            "    var s: MatcSurface;", *assigns]
    if len(by_side) == 2:
        body += ["    if (matc_front) {", f"        return vec4<f32>({by_side['front']}(s), 1.0);", "    }",
                 f"    return vec4<f32>({by_side['back']}(s), 1.0);"]
    else:
        (sd,) = by_side
        body += [f"    if ({'!' if sd == 'front' else ''}matc_front) {{",
                 "        discard;   // the side the output does not link is invisible", "    }",
                 f"    return vec4<f32>({by_side[sd]}(s), 1.0);"]
    body.append("}")
    return "\n".join(body) + "\n", {"inputs": inputs, "output": {"type": "vec4<f32>", "location": 0},
                                    "draws": by_side}


def _points_main(members, functions):
    """Compute shader over a buffer of surfaces (the evaluator's contract),
    used by matc.engines.wgpu_compute and usable by any engine."""
    stride = 3 * len(members)
    reads = [f"    s.{n} = vec3<f32>(matc_points[b + {3 * k}u], matc_points[b + {3 * k + 1}u], "
             f"matc_points[b + {3 * k + 2}u]);" for k, (n, _, _) in enumerate(members)]
    (sf, _), = functions
    g = FORM_GROUP
    src = f"""@group({g}) @binding(0) var<storage, read> matc_points: array<f32>;
@group({g}) @binding(1) var<storage, read_write> matc_values: array<f32>;
@group({g}) @binding(2) var<uniform> matc_count: vec4<u32>;     // x: how many points

@compute @workgroup_size({POINTS_LOCAL})
fn main(@builtin(global_invocation_id) gid: vec3<u32>)
{{
    let i = gid.x;
    if (i >= matc_count.x) {{
        return;
    }}
    let b = i * {stride}u;
    var s: MatcSurface;
{chr(10).join(reads)}
    let v = {sf.name}(s);
    matc_values[3u * i] = v.x;
    matc_values[3u * i + 1u] = v.y;
    matc_values[3u * i + 2u] = v.z;
}}
"""
    info = {"group": g, "local_size": [POINTS_LOCAL, 1, 1],
            "points": {"binding": 0, "stride_floats": stride,
                       "layout": [{"member": n, "floats": 3} for n, _, _ in members]},
            "values": {"binding": 1, "floats_per_point": 3}, "count": {"binding": 2, "type": "vec4<u32>"},
            "function": sf.name}
    return src, info


def _layer_expr(source) -> str:
    """WGSL for a bake-context layer source (context.POINT_LAYERS or constants)."""
    if isinstance(source, tuple):
        return WGSL.vec3_literal(source * 3 if len(source) == 1 else source)
    return {"u": "vec3<f32>(u)", "v": "vec3<f32>(v)", "x": "vec3<f32>(s.position.x)",
            "y": "vec3<f32>(s.position.y)", "z": "vec3<f32>(s.position.z)", "position": "s.position",
            "normal": "s.normal"}[source]


#: the compute form's uniform: the bake's directions and which part of the plane the image holds
BAKE_MEMBERS = (("normal", "vec3", 0), ("eye", "vec3", 0), ("view", "vec3", 0), ("origin", "ivec2", 0),
                ("whole", "ivec2", 0))


def _compute_main(functions, needs, context, side):
    """Compute shader baking one side over the bake plane of
    evaluate.plane_points into an rgba32float storage texture: pixel q of the
    image is pixel q + origin of a whole-sized plane (origin (0, 0) and whole
    the image's size bake the whole plane at once; an engine bakes tiles)."""
    (sf, _), = functions
    sets = []
    for layer, src in layer_sources(needs, context):
        sets.append(f"    s.{layer_field(layer)} = {_layer_expr(src)};")
    normal, eye, view = bake_directions(context, side)
    layout, size = struct_layout(BAKE_MEMBERS)
    lx, ly = LOCAL_SIZE
    g = FORM_GROUP
    src = f"""{_struct("MatcBake", [(e["name"], e["wgsl_type"], "") for e in layout])}
@group({g}) @binding(0) var matc_image: texture_storage_2d<rgba32float, write>;
@group({g}) @binding(1) var<uniform> matc_bake: MatcBake;

// The bake plane of evaluate.plane_points; row 0 of the image is the top (v near 1).
fn matc_bake_surface(p: vec2<i32>, size: vec2<i32>) -> MatcSurface
{{
    let u = matc_exact(f32(p.x) + 0.5) / f32(size.x);
    let v = matc_exact(f32(size.y - p.y) - 0.5) / f32(size.y);
    var s: MatcSurface;
    s.position = vec3<f32>(u, v, 0.0);
    s.normal = matc_bake.normal;
    s.eye = matc_bake.eye;
    s.view = matc_bake.view;
{chr(10).join(sets)}
    return s;
}}

@compute @workgroup_size({lx}, {ly})
fn main(@builtin(global_invocation_id) gid: vec3<u32>)
{{
    let q = vec2<i32>(gid.xy);
    let size = vec2<i32>(textureDimensions(matc_image));
    if (q.x >= size.x || q.y >= size.y) {{
        return;
    }}
    textureStore(matc_image, q, vec4<f32>({sf.name}(matc_bake_surface(q + matc_bake.origin, matc_bake.whole)), 1.0));
}}
"""
    values = {"normal": list(normal), "eye": list(eye), "view": list(view), "origin": [0, 0], "whole": None}
    info = {"group": g, "local_size": [lx, ly, 1],
            "image": {"name": "matc_image", "format": "rgba32float", "binding": 0, "row0": "top"},
            "bake": {"binding": 1, "struct": "MatcBake", "size": size,
                     "members": [dict(e, value=values[e["name"]]) for e in layout]},
            "side": side, "function": sf.name}
    return src, info


__all__ = ["FORMS", "INTERFACE_VERSION", "WgslResult", "emit_wgsl", "interface_json", "struct_layout",
           "wgsl_literal"]
