"""The physically based maps of a texture set (matc-bake(1), MAPS), derived
from the weights of the colour's lobes, all from the one evaluation.

A colour is a weighted sum of lighting terms (semantics.table's ``lobe``):
diffuse (light, volume), specular (reflection) and transmission
(transparency).  Each lobe's weight is, as for the reflection map, the
colour with that lobe's fragments white and every other lighting fragment
black, minus the colour with all of them black; the albedo map is the
diffuse weight (plus what has no lighting in it).  Where several reflections
or transparencies of different fall-off or index carry weight, each group of
equal shape gets its own weight, and roughness and ior are their means by
weight.  The weights are fragments of the set's material, planned once for
every derived map (the builder shares their variants), evaluated in the same
walk as the other maps; the maps are numpy formulas of them per band.

A metal tints its reflection with its own colour; a dielectric (a clear
coat, glass, water) reflects untinted, and little head-on (a Fresnel
fall-off: 0.04 for an index of 1.5).  So the reflection weight R splits into
a dielectric specular D, its untinted part (the least of its channels) up to
DIELECTRIC_F0, a dielectric's most head-on, and the metal M = R - D: what is
tinted, or brighter head-on than a dielectric reflects.  With |X| the mean
of X's channels' magnitudes, A the albedo, T the transmission weight and
S = |A| + |M| + |T| (what a metallic-roughness base colour is made of):

    metallic      |M| / S  (0 where S is 0)
    transmission  |T| / S
    opacity       1 - transmission
    roughness     sum |W_g| f_g / sum |W_g| over the reflection and
                  transparency groups g of fall-off f_g; 1 where none weighs
    ior           sum |W_g| n_g / sum |W_g| over the transparency groups of
                  index n_g; 1.5 where none weighs (glTF's default)
    base_color    A + M + T + metallic D: the diffuse colour where
                  dielectric, the reflection where metal, the tint of what
                  is transmitted
    specular      R / max(R's channels): the reflection's tint, white where
                  there is none (white where it is dielectric)
    orm           (1, roughness, metallic): no fragment defines occlusion
    hdrp_mask     (metallic, 1, 1, 1 - roughness): HDRP's mask map
    urp_metallic  (metallic, metallic, metallic, 1 - roughness)
    base_color_opacity  (base_color, opacity): Unity's base map, Godot's albedo
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from matc.backends.packages.needs import DEFAULT_IOR, IOR
from matc.diagnostics import diag
from matc.ir.fragments import Blender, BlendType, Color
from matc.ir.printer import describe
from matc.semantics.table import meaning

#: Maps of one channel, of three (a colour) and of four (packed with smoothness in A).
_SCALAR = ("metallic", "roughness", "transmission", "ior", "opacity")
_RGB = ("base_color", "specular", "orm")
_RGBA = ("hdrp_mask", "urp_metallic", "base_color_opacity")
DERIVED_MAPS = ("base_color", "specular", *_SCALAR, "orm", *_RGBA)
#: The maps whose values go above 1 (an integer file would clip them).
ABOVE_ONE = ("ior",)
#: The maps that read the roughness and the ior, so warn where they blend lobes.
_READ_ROUGHNESS = ("roughness", "orm", "hdrp_mask", "urp_metallic")
_ONE, _ZERO = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
#: The most a dielectric reflects head-on: ((n - 1) / (n + 1))^2 at an index n of 2 (glass, 1.5, is 0.04,
#: water 0.02, a clear coat or a glaze 0.04 to 0.1); an untinted reflection above it is a metal's.
DIELECTRIC_F0 = 1.0 / 9.0
#: The metallic share that is taken as none: what a float32 weight's rounding leaves between its channels.
ROUNDING = 1e-5


def channels_of(name: str) -> tuple:
    return ("Y",) if name in _SCALAR else ("R", "G", "B") if name in _RGB else ("R", "G", "B", "A")


@dataclass(frozen=True)
class Derived:
    """How one derived map is made of its inputs' pixels: the albedo, the
    specular and the transmission weights, then one weight per group."""
    name: str
    shapes: tuple = ()          # per group: (lobe, roughness, ior or None)
    metadata: tuple = ()        # what the file records besides: (attribute, value), ...

    def pixels(self, values: list, shared: Optional[dict] = None) -> np.ndarray:
        """The map's pixels of its inputs' ``values``; ``shared`` (a dict kept for one band) holds what
        the band's other derived maps of the same inputs already computed."""
        key = (tuple(id(v) for v in values), self.shapes)
        lobes = shared.get(key) if shared is not None else None
        if lobes is None:
            a, r, t, *groups = values
            lobes = LobePixels(a, r, t, groups, self.shapes)
            if shared is not None:
                shared[key] = lobes
        return FORMULAS[self.name](lobes)


class LobePixels:
    """One band's lobe weights and the quantities the formulas share, each computed once."""

    def __init__(self, a, r, t, groups, shapes):
        self.a, self.r, self.t, self.groups, self.shapes = a, r, t, groups, shapes
        self.dtype = a.dtype
        self.known: dict = {}

    def mag(self, x) -> np.ndarray:
        """|x|: the mean of its channels' magnitudes (three planes added: a reduction along them is slower)."""
        key = ("mag", id(x))
        if key not in self.known:
            q, total = self._scaled_sum(np.abs(x[..., 0]), np.abs(x[..., 1]), np.abs(x[..., 2]))
            mean = total * self.dtype.type(1.0 / 3.0)
            self.known[key] = mean if q == 1 else mean / q      # at most the largest channel: finite
        return self.known[key]

    def _scaled_sum(self, *planes, count: int = 0) -> tuple:
        """(q, the sum of ``planes`` times q): q is 1 or, where the sum overflows (weights near the
        format's maximum: a colour of 1e38s), the power of two that keeps it finite; a power of two scales
        exactly, so a share of sums scaled alike is what it is, not inf / inf = NaN.  (Overflow is raised,
        not looked for: a check of every pixel would be one more pass over the band each time.)"""
        try:
            with np.errstate(over="raise"):
                return 1, sum(planes[1:], planes[0])
        except FloatingPointError:
            q = self.dtype.type(_power_of_two_below(1.0 / (count or len(planes))))
            return q, sum((p * q for p in planes[1:]), planes[0] * q)

    def dielectric(self) -> np.ndarray:
        """D, one plane: the reflection's untinted part (its least channel) up to DIELECTRIC_F0."""
        def make():
            r = self.r
            least = np.minimum(np.minimum(r[..., 0], r[..., 1]), r[..., 2])
            return np.clip(least, 0, self.dtype.type(DIELECTRIC_F0))
        return self._once("dielectric", make)

    def metal(self) -> np.ndarray:
        """M = R - D: the reflection that is a metal's."""
        return self._once("metal", lambda: self.r - self.dielectric()[..., None])

    def fraction(self, x) -> np.ndarray:
        if "sum" not in self.known:     # S, times q where it overflows
            # no transmission (every T +-0: |T| is +0, which adds nothing to sums of magnitudes): two planes
            # summed, not three, scaled as three would be; the same bits, a third of S's passes fewer
            lobes = (self.a, self.metal()) if not self.t.any() else (self.a, self.metal(), self.t)
            self.known["sum"] = self._scaled_sum(*map(self.mag, lobes), count=3)
        q, s = self.known["sum"]
        with np.errstate(all="ignore"):
            share = (self.mag(x) if q == 1 else self.mag(x) * q) / s
            return np.clip(np.where(s > 0, share, 0), 0, 1).astype(self.dtype, copy=False)

    def blend(self, index: int, lobes: tuple, default: float) -> np.ndarray:
        """The weighted mean of the groups' shape ``index`` over ``lobes`` (``default`` where none weighs)."""
        pairs = [(self.mag(w), self.dtype.type(shape[index])) for w, shape in zip(self.groups, self.shapes)
                 if shape[0] in lobes]
        try:
            with np.errstate(over="raise"):
                total, weighted = self._weigh(pairs, 1)
        except FloatingPointError:      # as _scaled_sum: both sums times the same power of two
            most = max([1.0] + [float(abs(v)) for _, v in pairs])
            total, weighted = self._weigh(pairs, self.dtype.type(_power_of_two_below(1.0 / (len(pairs) * most))))
        with np.errstate(all="ignore"):
            return np.where(total > 0, weighted / total, self.dtype.type(default)).astype(self.dtype, copy=False)

    def _weigh(self, pairs: list, q) -> tuple:
        """(sum of the weights m, sum of m v), each m times ``q``, of (m, v) ``pairs``."""
        total = np.zeros(self.a.shape[:-1], dtype=self.dtype)
        weighted = np.zeros_like(total)
        for m, v in pairs:
            m = m if q == 1 else m * q
            total += m
            weighted += m * v
        return total, weighted

    def _once(self, name: str, make):
        if name not in self.known:
            self.known[name] = make()
        return self.known[name]

    def metallic(self):
        def make():
            m = self.fraction(self.metal())
            # a share below ROUNDING is the float error of an untinted reflection's channels, not a tint
            return np.where(m < self.dtype.type(ROUNDING), self.dtype.type(0), m)
        return self._once("metallic", make)

    def roughness(self):
        return self._once("roughness", lambda: np.clip(self.blend(1, ("specular", "transmission"), 1.0), 0, 1))

    def transmission(self):
        return self._once("transmission", lambda: self.fraction(self.t))


def _power_of_two_below(x: float) -> float:
    """The largest power of two at most ``x`` (> 0)."""
    return 2.0 ** math.floor(math.log2(x))


def _stack(*planes) -> np.ndarray:
    return np.stack(planes, axis=-1)


def _tint(p: LobePixels) -> np.ndarray:
    with np.errstate(all="ignore"):
        top = np.abs(p.r).max(axis=-1, keepdims=True)
        return np.where(top > 0, np.abs(p.r) / top, 1.0).astype(p.dtype)


def _base_color(p: LobePixels) -> np.ndarray:
    def make():
        with np.errstate(over="ignore"):    # lobes whose sum is past the format's largest: it is inf
            return (p.a + p.metal() + p.t + (p.metallic() * p.dielectric())[..., None]).astype(p.dtype)
    return p._once("base_color", make)


FORMULAS = {
    "metallic": lambda p: p.metallic()[..., None],
    "roughness": lambda p: p.roughness()[..., None],
    "transmission": lambda p: p.transmission()[..., None],
    "opacity": lambda p: (1 - p.transmission())[..., None],
    "ior": lambda p: p.blend(2, ("transmission",), DEFAULT_IOR)[..., None],
    "base_color": _base_color,
    # opacity in the base colour's alpha, where Unity's Lit and Godot's material read it (matc.run.presets)
    "base_color_opacity": lambda p: np.concatenate([_base_color(p), (1 - p.transmission())[..., None]], axis=-1),
    "specular": _tint,
    "orm": lambda p: _stack(np.ones_like(p.metallic()), p.roughness(), p.metallic()),
    "hdrp_mask": lambda p: _stack(p.metallic(), np.ones_like(p.metallic()), np.ones_like(p.metallic()),
                                  1 - p.roughness()),
    "urp_metallic": lambda p: _stack(p.metallic(), p.metallic(), p.metallic(), 1 - p.roughness()),
}


class LobeWeights:
    """The weight fragments of one colour, planned once for every derived
    map of a set (``build`` is matc.run.maps's builder of the set's material)."""

    def __init__(self, build, color: int, albedo: int):
        from matc.engines.evaluate import needed
        self.build, self.color = build, color
        material = build.material
        order = needed(material, color, build.context)
        self.lobed = {fid: material.fragments[fid] for fid in order if meaning(material.fragments[fid]).lobe}
        self.off = build.variant(color, lambda fid, frag: _ZERO, key="off")
        self.inputs = [albedo, self.weight("specular", self._of_lobe("specular")),
                       self.weight("transmission", self._of_lobe("transmission"))]
        groups: dict = {}
        for fid, frag in self.lobed.items():
            m = meaning(frag)
            if m.lobe != "diffuse":
                groups.setdefault((m.lobe, *m.lobe_shape(frag)), []).append(fid)
        self.groups = groups
        self.shapes = tuple(groups)
        for shape, fids in groups.items():
            whole = self._of_lobe(shape[0])
            # a lobe of one shape: its group's weight is the lobe's
            self.inputs.append(self.inputs[1 if shape[0] == "specular" else 2] if len(fids) == len(whole)
                               else self.weight(("group", *shape), fids))

    def _of_lobe(self, lobe: str) -> list:
        return [fid for fid, frag in self.lobed.items() if meaning(frag).lobe == lobe]

    def weight(self, key, fids) -> int:
        """The colour with the fragments ``fids`` white and the other lighting black, minus all of it black."""
        chosen = set(fids)
        on = self.build.variant(self.color, lambda fid, frag: _ONE if fid in chosen else _ZERO, key=key)
        if on == self.off:      # a colour without these fragments has none of their weight
            return self.build.add(Color(red=0.0, green=0.0, blue=0.0))
        return self.build.add(Blender(type=BlendType.SUBTRACT, data_a=on, data_b=self.off))

    def derived(self, name: str) -> Derived:
        """How derived map ``name`` is made of ``self.inputs``."""
        return Derived(name, self.shapes, self.metadata(name))

    def indices(self) -> list:
        """The transparencies' distinct refraction indices."""
        return sorted({s[2] for s in self.shapes if s[0] == "transmission"})

    def metadata(self, name: str) -> tuple:
        """A transmission map records the index its packages take (glTF's
        KHR_materials_ior holds one): its transparencies' (their mean where they differ)."""
        found = self.indices()
        if name != "transmission" or not found:
            return ()
        return ((IOR, repr(sum(found) / len(found))),)

    def blended(self, material, name: str) -> list:
        """W711 where map ``name`` blends lobes of different roughness or index into one value per pixel."""
        index, lobes, what = ((1, ("specular", "transmission"), "fall-offs") if name in _READ_ROUGHNESS else
                              (2, ("transmission",), "refraction indices") if name in ("ior", "transmission")
                              else (None, (), ""))
        shapes = [s for s in self.shapes if s[0] in lobes]
        if index is None or len({s[index] for s in shapes}) < 2:
            return []
        frags = [describe(fid, material.fragments[fid], material.ids_written)
                 + f" ({shape[index]:g})" for shape in shapes for fid in self.groups[shape]]
        first = next(fid for shape in shapes for fid in self.groups[shape])
        mean = ("the map is their mean by weight at each pixel" if name != "transmission" else
                f"a package takes their mean, {self.metadata(name)[0][1]}")
        return [diag("W711", f"{name} of material '{material.name}': {', '.join(frags)} have different {what}; "
                             f"{mean}, which one lobe of an engine's material only approximates",
                     material.fragments[first].span)]


def surface_lobes(material, side: str) -> frozenset:
    """The lobes ("specular", "transmission") that the material's colour
    output on ``side`` may reach, whichever path its alternatives take: what
    its packages hold besides a base colour (matc.backends.packages)."""
    from matc.diagnostics import MatcError
    from matc.engines.evaluate import output_root
    from matc.passes import needed_fragments
    from matc.semantics.table import read_links
    try:
        order = needed_fragments(material, output_root(material, "color", side),
                                 lambda frag, fid: read_links(frag, fid, None))
    except MatcError:       # no colour (the package refuses it) or a graph the bake refuses
        return frozenset()
    return frozenset(meaning(material.fragments[fid]).lobe for fid in order) - {None, "diffuse"}
