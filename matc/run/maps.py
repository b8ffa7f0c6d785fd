"""The maps of a texture set, defined once (matc-bake(1), MAPS), and the plan
that evaluates them all in one walk of the graph.

A set is planned as ONE material: the original fragments, plus, for each
*variant* of the lighting a map asks for, copies of just the fragments whose
value depends on the lighting (those that read light, volume, reflection or
transparency, directly or through others), with the lighting fragments
themselves replaced by constant colours.  Every other fragment (the noise,
the ramps, the uv) exists once and is computed once per band for every map
that needs it; ``evaluate_roots`` takes the maps' roots in one walk.

    color       the "color" output, lit by the bake context (as a --label bake)
    albedo      the "color" output with light and volume 1 and reflection and
                transparency 0: the surface's own colour, what an engine
                multiplies with its lighting
    reflection  the "color" output's weight of reflection: (light 0,
                reflection 1) minus (light 0, reflection 0), per channel
    height      the "displacement" output, one channel, normalised to [0, 1]
    normal      tangent-space normal from the displacement's slope
    base_color, metallic, roughness, specular, transmission, ior, opacity,
    orm, hdrp_mask, urp_metallic
                the physically based maps, derived from the colour's lobe
                weights (matc.run.pbr)
    LABEL       any other output label, as a --label bake
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.ir.fragments import (Alternative, Blender, BlendType, Color, Light, Material, Reflection, Transparency,
                               Volume, fragment_key, link_fields, relink)
from matc.ir.printer import describe
from matc.ir.context import BakeContext
from matc.semantics.table import affine_in, meaning, read_links
from matc.imageio.files import map_role
from matc.run.pbr import DERIVED_MAPS, LobeWeights, channels_of

#: The maps matc defines beyond the material's own output labels.
DEFINED_MAPS = ("color", "albedo", "normal", "height", "reflection", *DERIVED_MAPS)
NORMAL_CONVENTIONS = ("opengl", "directx")
HEIGHT_RANGES = ("normalized", "absolute")

_ONE, _ZERO = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
#: What each lighting fragment (semantics.table's ``lighting``) is replaced by,
#: per variant of the lighting.
VARIANTS = {
    "albedo": {Light: _ONE, Volume: _ONE, Reflection: _ZERO, Transparency: _ZERO},
    "reflection_on": {Light: _ZERO, Volume: _ZERO, Reflection: _ONE, Transparency: _ZERO},
    "reflection_off": {Light: _ZERO, Volume: _ZERO, Reflection: _ZERO, Transparency: _ZERO},
}


@dataclass(frozen=True)
class MapOptions:
    """How the data maps are made (matc-bake(1): --normal-strength,
    --normal-convention, --height-range)."""
    normal_strength: float = 1.0
    normal_convention: str = "opengl"       # +Y up (Blender, Unity, Godot, glTF); "directx": -Y (Unreal)
    height_range: str = "normalized"        # or "absolute": the displacement's own values

    def problems(self) -> list[str]:
        bad = []
        if self.normal_convention not in NORMAL_CONVENTIONS:
            bad.append(f"normal convention must be opengl or directx, not '{self.normal_convention}'")
        if self.height_range not in HEIGHT_RANGES:
            bad.append(f"height range must be normalized or absolute, not '{self.height_range}'")
        s = self.normal_strength
        if not (s == s and abs(s) < float("inf")):
            bad.append(f"normal strength must be a finite number, not {s}")
        return bad


@dataclass(frozen=True)
class PlannedMap:
    """One map of a set: which fragment of the set's material it reads and
    how that becomes the file's channels."""
    name: str
    kind: str           # "rgb": the root's colour; "height": its one channel; "normal": its slope;
                        # "derived": derive's formula of the inputs' colours (matc.run.pbr)
    root: int           # fragment id in SetPlan.material
    role: str           # "color" (sRGB in 8/16-bit files) or "data" (linear everywhere)
    channels: tuple
    inputs: tuple = ()  # a derived map's fragments
    derive: Optional[object] = None     # a derived map's matc.run.pbr.Derived


@dataclass(frozen=True)
class SetPlan:
    material: Material          # the original fragments plus the variants' copies
    context: BakeContext        # the bake context, with the copied alternatives' choices
    maps: tuple                 # PlannedMap, in the order asked for
    warnings: tuple = ()        # diagnostics (W710: albedo of a material that is not separable)
    tiles: Optional[bool] = None  # a --tileable bake: whether every map tiles (None: not asked)

    @property
    def roots(self) -> list:
        """The fragments a band evaluates at the pixels' samples (each once)."""
        return list(dict.fromkeys(r for m in self.maps
                                  for r in (m.inputs if m.kind == "derived" else (m.root,))))

    @property
    def slope_root(self) -> Optional[int]:
        """The displacement a normal map differentiates (at the pixels' samples, one of the roots, and one
        sample around each band)."""
        return next((m.root for m in self.maps if m.kind == "normal"), None)


def unknown_map_error(name: str, material: Material) -> MatcError:
    labels = sorted({o.label for _, o in material.outputs()} - set(DEFINED_MAPS))
    known = ", ".join([*DEFINED_MAPS, *labels])
    return MatcError([diag("E901", f"no map '{name}' for material '{material.name}' (known maps: {known})")])


def _root(material: Material, label: str, side: str, map_name: str) -> int:
    from matc.engines.evaluate import output_root
    try:
        return output_root(material, label, side)
    except MatcError as e:
        if map_name == label:
            raise
        first = e.diagnostics[0]
        raise MatcError([dataclasses.replace(first, message=f"map '{map_name}' needs the '{label}' output: "
                                                            f"{first.message}")]) from None


def _needed(material: Material, root: int, context: BakeContext) -> list:
    from matc.engines.evaluate import needed
    return needed(material, root, context)


def _lit(material: Material, order: list, context: BakeContext) -> set:
    """The fragments of ``order`` (inputs first) whose value depends on the lighting."""
    lit: set = set()
    for fid in order:
        frag = material.fragments[fid]
        if meaning(frag).lighting or any(r in lit for r in read_links(frag, fid, context)):
            lit.add(fid)
    return lit


def _affine_in_lighting(frag, fid, lit: set, context) -> bool:
    """Whether ``frag`` is an affine function of its lit inputs (given the
    others), so that a colour built of such steps is a sum of terms
    ``factor x lighting`` plus a part without lighting."""
    return affine_in(frag, {n for n in link_fields(frag) if getattr(frag, n) in lit})


def not_separable(material: Material, root: int, context: BakeContext) -> list:
    """W710 for each fragment through which the lighting reaches ``root``
    other than as a sum of products with it (a ramp over light(), light x light),
    once per message and span: one call can be several fragments
    (saturate() is a min and a max, both "clamp at L:C")."""
    order = _needed(material, root, context)
    lit = _lit(material, order, context)
    out = []
    for fid in order:
        frag = material.fragments[fid]
        if fid in lit and not meaning(frag).lighting \
                and any(r in lit for r in read_links(frag, fid, context)) \
                and not _affine_in_lighting(frag, fid, lit, context):
            found = diag("W710", f"albedo of material '{material.name}': {describe(fid, frag, material.ids_written)}"
                                 f" is not a sum of products with the lighting, so the colour does not "
                                 f"separate into albedo x light; the albedo map is its value with light 1 "
                                 f"and reflection 0", frag.span)
            if found not in out:
                out.append(found)
    return out


class _Builder:
    """The set's material, grown one lighting variant at a time."""

    def __init__(self, material: Material, context: BakeContext):
        self.material = material
        self.fragments = dict(material.fragments)
        self.choices: dict = {}
        self.variants: dict = {}        # (root, key) -> the variant's root: each made once for all maps
        self.added: dict = {}           # what an added fragment computes -> its id
        self.next_id = max(self.fragments, default=-1) + 1
        self.context = context

    def add(self, frag) -> int:
        """``frag``'s id: a new one, or that of the fragment added before that computes the same of the
        same inputs (one band's walk computes it once).  Variants copy much alike: every variant but the
        albedo's turns the light black, so ``stone * light`` is one ``stone * black`` for all of them, and a
        lobe without fragments (a set's transmission where no transparency is) is the whole "off"
        variant, whose weight is then 0.  A fragment whose value depends on its id (a noise's tiling,
        an alternative's choice) is never shared."""
        key = None if isinstance(frag, Alternative) or meaning(frag).scene_args else \
            (fragment_key(frag), frag.span, frag.name)
        if key in self.added:
            return self.added[key]
        fid = self.next_id
        self.next_id += 1
        self.fragments[fid] = frag
        if key is not None:
            self.added[key] = fid
        return fid

    def variant(self, root: int, constants, key=None) -> int:
        """The copy of ``root`` with the lighting fragments replaced by
        ``constants`` (type -> colour, or (id, fragment) -> colour); only what
        depends on the lighting is copied.  A variant of the same ``key``
        (None: one per call) is made once."""
        if key is not None and (root, key) in self.variants:
            return self.variants[(root, key)]
        got = self._variant(root, constants if callable(constants) else (lambda fid, frag: constants[type(frag)]))
        if key is not None:
            self.variants[(root, key)] = got
        return got

    def _variant(self, root: int, constant_of) -> int:
        order = _needed(self.material, root, self.context)
        lit = _lit(self.material, order, self.context)
        if root not in lit:
            return root
        copies: dict = {}
        for fid in order:
            if fid not in lit:
                continue
            frag = self.material.fragments[fid]
            if meaning(frag).lighting:
                r, g, b = constant_of(fid, frag)
                new = Color(red=r, green=g, blue=b, span=frag.span, name=frag.name)
            else:
                new = relink(frag, copies)
            copies[fid] = self.add(new)
            if isinstance(frag, Alternative):       # the copy takes the original's path
                self.choices[copies[fid]] = self.context.choice(fid, frag.name)
        return copies[root]

    def plan(self, maps: tuple, warnings: list) -> SetPlan:
        ctx = self.context
        if self.choices:
            ctx = ctx.replace(alternatives={**ctx.alternatives, **self.choices})
        return SetPlan(self.material.with_fragments(self.fragments), ctx, maps, tuple(warnings))


def _colour_map(name: str, material: Material, side: str, build: _Builder, warnings: list) -> PlannedMap:
    """color, albedo or reflection: the colour output or one of its variants' weights."""
    context = build.context
    color = _root(material, "color", side, name)
    if name == "color":
        return PlannedMap(name, "rgb", color, "color", ("R", "G", "B"))
    if name == "albedo":
        warnings.extend(w for w in not_separable(material, color, context) if w not in warnings)
        return PlannedMap(name, "rgb", build.variant(color, VARIANTS["albedo"], key="albedo"), map_role(name),
                          ("R", "G", "B"))
    on = build.variant(color, VARIANTS["reflection_on"], key="reflection_on")
    off = build.variant(color, VARIANTS["reflection_off"], key="off")
    # a colour without lighting has no reflection in it: its weight is 0, not the colour
    weight = build.add(Color(red=0.0, green=0.0, blue=0.0) if on == off else
                       Blender(type=BlendType.SUBTRACT, data_a=on, data_b=off))
    return PlannedMap(name, "rgb", weight, map_role(name), ("R", "G", "B"))


def _derived_map(name: str, material: Material, side: str, build: _Builder, lobes: dict,
                 warnings: list) -> PlannedMap:
    """A physically based map (matc.run.pbr), the colour's lobe weights planned once for all of them."""
    if "weights" not in lobes:
        color = _root(material, "color", side, name)
        warnings.extend(w for w in not_separable(material, color, build.context) if w not in warnings)
        lobes["weights"] = LobeWeights(build, color, build.variant(color, VARIANTS["albedo"], key="albedo"))
    weights = lobes["weights"]
    warnings.extend(w for w in weights.blended(material, name) if w not in warnings)
    return PlannedMap(name, "derived", weights.inputs[0], map_role(name), channels_of(name),
                      inputs=tuple(weights.inputs), derive=weights.derived(name))


def _label_map(name: str, material: Material, side: str) -> PlannedMap:
    """An output label's own value (displacement: its one-channel height), as a --label bake makes it."""
    root = _root(material, name, side, name)
    if name == "displacement":
        return PlannedMap(name, "height", root, map_role(name), ("Y",))
    return PlannedMap(name, "rgb", root, map_role(name), ("R", "G", "B"))


def plan_set(material: Material, names, side: str, context: BakeContext, *, labels_first: bool = False) -> SetPlan:
    """The plan of maps ``names`` of ``material`` (MatcError: E901 for an
    unknown map, E701 for a map whose output the material lacks).
    ``labels_first``: a single ``--label`` bake, where a name is the output of
    that label when the material has one, and E701 when it is neither one
    nor a defined map (the set's maps are always the defined ones)."""
    labels = {o.label for _, o in material.outputs()}
    if labels_first:
        labels |= {n for n in names if n not in DEFINED_MAPS}
    build = _Builder(material, context)
    maps, warnings, lobes = [], [], {}
    for name in dict.fromkeys(names):       # a map asked for twice is written once
        if labels_first and name in labels and name != "color":
            maps.append(_label_map(name, material, side))
        elif name in ("color", "albedo", "reflection"):
            maps.append(_colour_map(name, material, side, build, warnings))
        elif name in DERIVED_MAPS:
            maps.append(_derived_map(name, material, side, build, lobes, warnings))
        elif name in ("height", "normal"):
            disp = _root(material, "displacement", side, name)
            maps.append(PlannedMap(name, "height", disp, map_role(name), ("Y",)) if name == "height"
                        else PlannedMap(name, "normal", disp, map_role(name), ("R", "G", "B")))
        elif name in labels:
            maps.append(_label_map(name, material, side))
        else:
            raise unknown_map_error(name, material)
    return build.plan(tuple(maps), warnings)
