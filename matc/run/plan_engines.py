"""Which engine bakes a texture set, and how: one choice for every bake
(``--engine``, ``auto`` resolved by matc.engines.bands.resolve_engine), a
single ``--label`` bake being a set of one map.

numpy evaluates every root of the set in one walk of its graph per band
(matc.run.map_bands.set_band).  Any other engine (gl, wgpu, one registered
by hand) bakes one output per shader: each root of the set becomes the
output it already is (a --label bake's own) or one added to a copy of the
set's material under a name of its own, and is started on that engine; a
band is then each root's band, composed into the maps as numpy's is.  The
heights a normal map's slopes are taken of are numpy's whatever the engine
(the band's samples and one ring around it, in one walk of the slope root),
so a normal map is the same on every engine.

``auto`` resolves as for any bake (matc.engines.bands.resolve_engine) when
the set has one root (a single bake, a set of one map), and takes numpy for
several: its one walk shares their graph, where another engine compiles and
runs a shader per root.  Measured on this 2-core machine (load 10, 512² of
marble's color, albedo and roughness, two roots): numpy 0.85 and 0.96 CPU
seconds, gl on llvmpipe 1.73 and 1.06.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

from matc.engines import registry
from matc.engines.bands import StartedEngine, resolve_engine, start_engine
from matc.ir.fragments import Output
from matc.run.map_bands import band_points, compose_band, set_band

#: Why a set of several maps is baked by numpy, for the files' matc:engine and --format json.
ENGINE_NOTE = "numpy (a texture set is one evaluation of every map; gl bakes one output per shader)"
#: The label a root without an output of its own gets in the engine's copy of the material.
ROOT_LABEL = "matc_map_{}"


@dataclass
class RootBands:
    """A band of every map of ``plan``, its roots baked each by its own
    started engine (pickles where their bands do)."""
    plan: object                # matc.run.maps.SetPlan
    settings: object
    options: object             # matc.run.maps.MapOptions
    engines: list               # StartedEngine per root of plan.roots

    def __call__(self, rows: tuple) -> dict:
        got = {root: eng.band(rows) for root, eng in zip(self.plan.roots, self.engines)}
        return compose_band(self.plan, self.settings, self.options, rows, got)

    def close(self) -> None:
        for eng in self.engines:
            eng.close()


def root_labels(material, side: str) -> dict:
    """root -> the label whose output's ``side`` links to it (the last output
    of a label, as output_root takes it)."""
    from matc.diagnostics import MatcError
    from matc.engines.evaluate import output_root
    got = {}
    for label in dict.fromkeys(o.label for _, o in material.outputs()):
        try:
            got.setdefault(output_root(material, label, side), label)
        except MatcError:           # no such side: nothing to bake of it
            pass
    return got


def with_root_outputs(plan, side: str) -> tuple:
    """(plan's material with an output for every root that has none, root -> its label)."""
    have = root_labels(plan.material, side)
    fragments = dict(plan.material.fragments)
    labels = {}
    next_id = max(fragments, default=-1) + 1
    for root in plan.roots:
        if root not in have:
            have[root] = ROOT_LABEL.format(root)
            fragments[next_id] = Output(label=have[root], front=root, back=root)
            next_id += 1
        labels[root] = have[root]
    material = plan.material if len(fragments) == len(plan.material.fragments) else \
        plan.material.with_fragments(fragments)
    return material, labels


def start_plan_engine(plan, settings, options, *, single: bool = False) -> StartedEngine:
    """The engine set up for every band of ``plan``: numpy's one walk, or
    each root on the engine ``settings.engine`` resolves to (see the module
    docstring).  ``single``: a --label bake, whose files name the engine as
    they always have (a set's numpy files carry ENGINE_NOTE)."""
    if settings.engine == registry.AUTO and len(plan.roots) > 1:
        name, passed = registry.REFERENCE, [f"others: {len(plan.roots)} roots are one walk of the graph on "
                                            "numpy, a shader each elsewhere"]
    else:
        name, passed = resolve_engine(settings, plan.material)
    if name == registry.REFERENCE:
        band = functools.partial(set_band, plan, settings, options)     # pickles: band workers take it too
        return StartedEngine(name, name if single else ENGINE_NOTE, band, True, band_points(plan, settings), passed,
                             process_safe=True)
    material, labels = with_root_outputs(plan, settings.side)
    started: list = []
    try:
        for root in plan.roots:
            started.append(start_engine(material, dataclasses.replace(settings, label=labels[root]),
                                        plan.context))
    except BaseException:
        for eng in started:
            eng.close()
        raise
    first = started[0] if started else None
    if first is None:                   # nothing but a normal map: its slope is numpy's
        return start_plan_engine(plan, dataclasses.replace(settings, engine=registry.REFERENCE), options,
                                 single=single)
    return StartedEngine(first.name, first.description, RootBands(plan, settings, options, started),
                         all(e.thread_safe for e in started), min(e.band_points for e in started),
                         first.passed_over, all(e.process_safe for e in started),
                         next((e.note for e in started if e.note), ""))
