"""What every fragment type means, written once (no numpy).

Plan.  Each fragment type has one definition here: which of its links it
reads, how its fields are cleaned up (normal falloff, refraction index, volume
wrap, the alternative's chosen path), and its value, written against an
*array namespace* ``xp`` (see :mod:`matc.semantics.xp` for the contract).
Three namespaces realise it:

* Python floats, :data:`matc.semantics.xp.SCALAR`: the constant folder
  (matc.passes.fold) and the lowering of constant expressions;
* numpy arrays of one dtype, ``matc.engines.evaluate``: the evaluator, which
  adds the scene (points, lights, environment, bitmaps) to the namespace;
* a recorder, ``matc.backends.glsl.record``: it builds a graph of the
  operations and prints it as GLSL, so a float32 GPU performs the float32
  evaluator's operations in the evaluator's order.

Modules: :mod:`xp` (the contract, the scalar namespace), :mod:`arithmetic`
(color, blender, clamp, matrix), :mod:`ramp`, :mod:`lighting` (light,
volume, reflection, transparency), :mod:`environment` (what the environment
shows, its irradiance), :mod:`surface` (view, geometry, texture, animation),
:mod:`bitmap` (the look-up of a texture or an image environment),
:mod:`noise` (the noise fragment; its tables in :mod:`noise_tables`),
:mod:`alternative`, and :mod:`table`, which maps each fragment type to its
meaning and is what the folder, the evaluator and the GLSL writer look up.

What stays written once per namespace is what is a primitive of the
namespace, not a meaning: the IEEE operations GLSL leaves open (division,
minimum, maximum: library functions there), ``atan2``/``asin`` (numpy's libm;
float kernels in GLSL, whose built-ins are too coarse), and the lattice walks
of noise (numpy's is restructured for speed, GLSL's loops over the same
tables; tests hold them to the same bits).
"""
