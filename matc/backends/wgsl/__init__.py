"""The WGSL back-end (``matc compile --target wgsl``): the GLSL back-end's
recording of each fragment's meaning, printed a second time by the WGSL
dialect (``dialect``), with the library helpers in WGSL (``library``,
``lib/*.wgsl``) and WebGPU's resources (``forms``).  What a fragment computes
is decided once, in matc.semantics; see matc.backends.glsl."""
from matc.backends.wgsl.dialect import WGSL, wgsl_literal
from matc.backends.wgsl.forms import (BAKE_MEMBERS, FORMS, INTERFACE_VERSION, POINTS_LOCAL, WgslResult,
                                      emit_wgsl, interface_json, struct_layout)
from matc.backends.wgsl.schema import INTERFACE_SCHEMA

__all__ = ["BAKE_MEMBERS", "FORMS", "INTERFACE_SCHEMA", "INTERFACE_VERSION", "POINTS_LOCAL", "WGSL", "WgslResult",
           "emit_wgsl", "interface_json", "struct_layout", "wgsl_literal"]
