"""What every fragment type means, written once (no numpy).

Plan.  Each fragment type has one definition here: which of its links it
reads, how its fields are cleaned up (normal falloff, refraction index, volume
wrap, the alternative's chosen path), and its value, written against an
*array namespace* ``xp`` (see :mod:`matc.semantics.xp` for the contract).
Three namespaces realise it:

* Python floats, :data:`matc.semantics.xp.SCALAR`: the constant folder
  (matc.passes.fold) and the lowering of constant expressions;
* numpy arrays of one dtype, ``matc.runtime.evaluate``: the evaluator, which
  adds the scene (points, lights, environment, bitmaps) to the namespace;
* a recorder, ``matc.backends.glsl.record``: it builds a graph of the
  operations and prints it as GLSL, so a float32 GPU performs the float32
  evaluator's operations in the evaluator's order.

Modules: :mod:`xp` (the contract, the scalar namespace), :mod:`arithmetic`
(color, blender, clamp, matrix), :mod:`ramp`, :mod:`lighting` (light,
volume, reflection, transparency), :mod:`surface` (view, geometry, texture,
animation), :mod:`noise` (the noise fragment; its tables in
:mod:`noise_tables`), :mod:`alternative`, and :mod:`table`, which maps each
fragment type to its meaning and is what the folder, the evaluator and the
GLSL writer look up.

What stays two-sided is what the namespaces reach outside the arithmetic:
looking up an environment or a bitmap, iterating over the scene's lights and
the lattice walk of noise; each namespace provides those as primitives (see
:mod:`xp`), and the GLSL ones live in ``matc/backends/glsl/lib/*.glsl``.
"""
