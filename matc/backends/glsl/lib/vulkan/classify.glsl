// The Vulkan dialect's pins (matc-compile(1), SPIR-V): naga, wgpu's SPIR-V
// reader, drops NoContraction, so 'precise' does not reach the driver, which
// then rewrites as WGSL lets it (see the WGSL library's classify.wgsl, whose
// decisions these are).  The class of a float32 is read from its bits (x != x
// may be folded to false under fast-math).  matc_f32 makes a float32 of bits
// at run time, plus matc_exact_zero: NaN and the infinities may not be
// constants (naga, wgpu's SPIR-V reader, refuses a NaN one), and glslang's
// HLSL front end inlines a function and folds asfloat(0x7fc00000u) into one.
float matc_f32(uint bits)
{
    return uintBitsToFloat(bits + matc_exact_zero);
}

bool matc_isnan(float x)
{
    return (floatBitsToUint(x) & 0x7fffffffu) > 0x7f800000u;
}

bvec3 matc_isnan(vec3 p)
{
    return greaterThan(floatBitsToUint(p) & uvec3(0x7fffffffu), uvec3(0x7f800000u));
}

bool matc_isinf(float x)
{
    return (floatBitsToUint(x) & 0x7fffffffu) == 0x7f800000u;
}

bvec3 matc_isinf(vec3 p)
{
    return equal(floatBitsToUint(p) & uvec3(0x7fffffffu), uvec3(0x7f800000u));
}

// The value of x, its bits plus matc_exact_zero (0, set by the engine, in a
// read-only storage buffer, whose values no driver inlines, as lavapipe does
// a uniform block's): no compiler can rewrite an operation across it.
float matc_exact(float x)
{
    return uintBitsToFloat(floatBitsToUint(x) + matc_exact_zero);
}

vec3 matc_exact(vec3 v)
{
    return uintBitsToFloat(floatBitsToUint(v) + uvec3(matc_exact_zero));
}

float matc_sqrt(float x)
{
    return matc_exact(sqrt(x));
}
