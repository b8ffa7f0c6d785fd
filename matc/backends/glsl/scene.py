"""What a shader reads besides its surface: the scene's uniforms (lights,
environment, bitmaps, animations), with their values under the context the
code is emitted for, and the collection of what one shader needs."""
from __future__ import annotations

from matc.backends.glsl.library import helpers
from matc.backends.glsl.literals import const_value
from matc.diagnostics import MatcError, diag


def usage_error(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


class Needs:
    """Everything the emitted functions read, collected while emitting, so that
    only that is declared."""

    def __init__(self, library=helpers):
        self.library = library          # () -> the helpers by name (GLSL's, or another language's)
        self.helpers: dict = {}         # name -> None (an ordered set)
        self.layers: dict = {}          # layer name -> None
        self.uniforms: dict = {}        # uniform name -> declaration and interface entry
        self.bitmaps: dict = {}         # bitmap node id -> None

    def helper(self, name: str) -> str:
        for d in self.library()[name].needs:
            self.helper(d)
        self.helpers.setdefault(name, None)
        return name


MAX_LIGHTS = 8
ENV_KINDS = {"uniform": 0, "sky": 1, "image": 2}
#: bitmap layer names -> the component of the RGBA bitmap sampler they read
#: (evaluate.Image.channel's conventions; an engine binds a grey image, Y, as
#: R = G = B)
BITMAP_COMPONENTS = {"color_r": 0, "r": 0, "color_g": 1, "g": 1, "color_b": 2, "b": 2,
                     "color_a": 3, "alpha": 3, "a": 3, "y": 0}


def declare_uniform(needs: "Needs", name: str, gtype: str, meaning: str, value=None, array: int = 0):
    """Declare a uniform once.  ``value``: its value under the context the code
    is emitted for (a Python number, triple, or list of them for an array),
    written as the initialiser and kept in the interface, where an engine (and
    matc.engines.gl_compute) reads what to set."""
    if name not in needs.uniforms:
        decl = f"uniform {gtype} {name}" + (f"[{array}]" if array else "")
        if value is not None:
            init = (f"{gtype}[{array}]({', '.join(const_value(gtype, v) for v in value)})" if array
                    else const_value(gtype, value))
            decl += f" = {init}"
        jv = value
        if array and value is not None:
            jv = [list(v) for v in value]
        elif isinstance(value, tuple):
            jv = list(value)
        needs.uniforms[name] = {"declaration": decl + ";", "name": name, "type": gtype,
                                "array": array or None, "meaning": meaning, "value": jv}
    return name


def light_uniforms(needs: "Needs", context):
    from matc.ir.context import normalize
    if len(context.lights) > MAX_LIGHTS:
        raise usage_error(f"the GLSL interface holds {MAX_LIGHTS} lights; the context has {len(context.lights)}")
    lights = list(context.lights)
    vecs, cols = [], []
    for li in lights:
        v = normalize(li.vector, "light direction") if li.kind == "directional" else li.vector
        vecs.append(tuple(float(c) for c in v) + (1.0 if li.kind == "point" else 0.0,))
        cols.append(tuple(float(c) for c in li.color))
    pad = MAX_LIGHTS - len(lights)
    vecs += [(0.0, 0.0, 0.0, 0.0)] * pad
    cols += [(0.0, 0.0, 0.0)] * pad
    declare_uniform(needs, "matc_light_count", "int", f"how many of the lights are on (at most {MAX_LIGHTS})",
                    len(lights))
    declare_uniform(needs, "matc_light_vector", "vec4", "per light: xyz = unit direction towards a directional "
                    "light (w = 0) or a point light's position (w = 1; attenuation 1/d^2)", vecs, MAX_LIGHTS)
    declare_uniform(needs, "matc_light_color", "vec3", "per light: its colour", cols, MAX_LIGHTS)


def environment_uniforms(needs: "Needs", context, image: bool):
    """The environment's uniforms; ``image``: also the sampler (only a look-up
    along a direction reads it; ambient light reads the precomputed irradiance
    coefficients)."""
    env = context.environment
    f3 = lambda v: tuple(float(c) for c in v)   # noqa: E731
    declare_uniform(needs, "matc_env_kind", "int", "environment: 0 uniform colour, 1 sky gradient in z, "
                    "2 equirectangular image (z up)", ENV_KINDS[env.kind])
    declare_uniform(needs, "matc_env_color", "vec3", "uniform environment colour", f3(env.color))
    declare_uniform(needs, "matc_env_zenith", "vec3", "sky colour straight up", f3(env.zenith))
    declare_uniform(needs, "matc_env_ground", "vec3", "sky colour straight down", f3(env.ground))
    if image:
        declare_uniform(needs, "matc_env_image", "sampler2D", "equirectangular environment: RGBA (grey as R = G = B), "
                        "row 0 (the top, +z) at texel row 0; any filter and wrap (texels are fetched)")
    declare_uniform(needs, "matc_env_irradiance", "vec3", "image environment: the coefficients of its irradiance "
                    "(the ambient light it gives) on 1, x, y, z, xy, yz, xz, 3z^2 - 1, x^2 - y^2 of the normal "
                    "(spherical harmonics of orders 0 to 2; matc.imageio.envmap computes them)",
                    [(0.0, 0.0, 0.0)] * 9, array=9)
