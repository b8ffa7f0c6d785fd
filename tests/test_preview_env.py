"""matc preview lit by an environment: the studio image, reflections, the
irradiance of an image, OpenColorIO tone mapping, bad environments."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from cli_support import matc
from robust_support import run_subprocess

from matc.compiler import compile_paths
from matc.diagnostics import MatcError
from matc.run import preview as pv
from matc.run import studio
from matc.ir.context import STUDIO_ENVIRONMENT, BakeContext, Environment, parse_environment
from matc.imageio.envmap import irradiance_coefficients, texel_directions
from matc.engines.evaluate import evaluate, load_image
from matc.imageio.tonemap import DisplayTransform

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
F64 = np.float64


def write_exr(path, px):
    px = np.ascontiguousarray(px, dtype=np.float32)
    spec = oiio.ImageSpec(px.shape[1], px.shape[0], px.shape[2], "float")
    o = oiio.ImageOutput.create(str(path))
    assert o.open(str(path), spec) and o.write_image(px)
    o.close()
    return str(path)


def read(path):
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    return spec, np.asarray(buf.get_pixels(oiio.UINT8)).reshape(spec.height, spec.width, -1)


def world_to_pixel(x, y, size):
    return int((1.0 - y / pv.VIEW_HALF) / 2.0 * size), int((x / pv.VIEW_HALF + 1.0) / 2.0 * size)


# --------------------------------------------------------------------------- the studio


def test_the_bundled_studio_is_what_the_script_draws(tmp_path):
    bundled = load_image(str(STUDIO_ENVIRONMENT)).pixels
    assert bundled.shape == (studio.STUDIO_SIZE[1], studio.STUDIO_SIZE[0], 3)
    assert np.array_equal(bundled, studio.studio_pixels())
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    studio.write_studio(str(a))
    studio.write_studio(str(b))
    assert a.read_bytes() == b.read_bytes()
    assert bundled.max() > 1.0            # highlights: values above 1


def test_studio_is_the_preview_default_and_a_spelling_everywhere():
    assert parse_environment("studio") == Environment("image", file=str(STUDIO_ENVIRONMENT))
    assert pv.preview_context().environment == Environment("image", file=str(STUDIO_ENVIRONMENT))
    mine = Environment("uniform", color=(1.0, 0.5, 0.25))
    assert pv.preview_context(BakeContext(environment=mine)).environment == mine


def test_a_mirror_shows_the_key_light_where_it_should(compiled, tmp_path):
    m = compiled("material mirror { output color(front: reflection()) }", tmp_path)
    size = 96
    px = pv.render(m, pv.PreviewSettings(size=size, samples=1))
    lum = px.sum(axis=2)
    row, col = np.unravel_index(np.argmax(lum), lum.shape)
    # the mirror reflects the key box where the normal halves the key direction and the viewer's
    key = np.array(studio.KEY) / np.linalg.norm(studio.KEY)
    n = key + np.array([0.0, 0.0, 1.0])
    n /= np.linalg.norm(n)
    want = world_to_pixel(n[0], n[1], size)
    assert abs(row - want[0]) <= 4 and abs(col - want[1]) <= 4, ((row, col), want)
    assert lum[row, col] > 3 * 3.0                      # the box's HDR radiance, not a grey
    flat = pv.render(m, pv.PreviewSettings(size=size, samples=1),
                     BakeContext(environment=Environment("uniform", color=(0.3, 0.3, 0.3))))
    r, c = world_to_pixel(0.0, 0.0, size)
    assert np.allclose(flat[r, c], 0.3) and not np.allclose(flat[row, col], px[row, col])


def test_transparency_that_misses_the_backdrop_sees_the_environment():
    from matc.ir.fragments import Transparency
    # a ray leaving a wall of ior 1 straight on goes to the backdrop; one turned back to +z cannot
    pts = {"normal": np.array([[0.0, 0.0, -1.0]]), "position": np.array([[0.0, 0.0, 1.0]])}
    env = BakeContext(environment=Environment("uniform", color=(0.9, 0.1, 0.4)))
    got = pv.behind(Transparency(refraction_index=1.0), pts, "back", env)
    assert got[0].tolist() == pytest.approx([0.9, 0.1, 0.4])
    assert pv.behind(Transparency(refraction_index=1.0), pts, "back")[0].tolist() == list(pv.CHECKER_MEAN)


# --------------------------------------------------------------------------- irradiance of an image


def _brute_irradiance(px, n):
    """(1/pi) * the integral of L(d) max(0, n.d) over the sphere, texel by texel."""
    h, w = px.shape[:2]
    d = texel_directions(w, h)
    solid = np.hypot(d[..., 0], d[..., 1]) * (2 * math.pi / w) * (math.pi / h)
    cos = np.maximum(d @ np.asarray(n, dtype=F64), 0.0)
    return (px * (cos * solid)[..., None]).sum(axis=(0, 1)) / math.pi


def test_irradiance_of_a_uniform_and_a_linear_environment_is_exact():
    h, w = 64, 128
    k = irradiance_coefficients(np.full((h, w, 3), 0.7))
    assert k[0] == pytest.approx((0.7,) * 3, rel=1e-3)
    assert all(abs(c) < 1e-3 for row in k[1:] for c in row)
    z = texel_directions(w, h)[..., 2]
    sky = 0.5 + 0.3 * z                                   # a + b z gives a + (2/3) b n.z, as the sky does
    k = irradiance_coefficients(np.repeat(sky[..., None], 3, axis=2))
    assert k[0][0] == pytest.approx(0.5, rel=1e-3) and k[3][0] == pytest.approx(0.2, rel=1e-3)


def test_irradiance_of_the_studio_is_close_to_the_cosine_integral():
    px = studio.studio_pixels().astype(F64)
    k = np.array(irradiance_coefficients(px))
    rng = np.random.default_rng(3)
    worst = 0.0
    brightest = 0.0
    for _ in range(40):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        x, y, z = n
        terms = np.array([1, x, y, z, x * y, y * z, x * z, 3 * z * z - 1, x * x - y * y])
        sh = terms @ k
        exact = _brute_irradiance(px, n)
        worst = max(worst, float(np.max(np.abs(sh - exact))))
        brightest = max(brightest, float(exact.max()))
    assert worst < 0.1 * brightest        # measured: 0.031 of 0.58 (orders 0-2 smooth the sharp boxes)


def test_ambient_light_from_an_image_depends_on_the_normal(compiled, tmp_path):
    h, w = 32, 64
    z = texel_directions(w, h)[..., 2]
    path = write_exr(tmp_path / "env.exr", np.repeat((z > 0)[..., None], 3, axis=2).astype(np.float32))
    ctx = BakeContext(environment=Environment("image", file=path))
    m = compiled("material a { output color(front: light(ambient)) }", tmp_path)
    pts = {"u": np.zeros(2), "v": np.zeros(2), "normal": np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]),
           "eye": (0.0, 0.0, 1.0), "position": np.zeros((2, 3)), "view": np.array([[0.0, 0.0, 1.0]] * 2)}
    up, down = evaluate(m, points=pts, context=ctx, dtype=F64)
    assert up[0] > 0.9 and down[0] < 0.1          # the lit half above, the dark half below
    assert up[0] == pytest.approx(_brute_irradiance(load_image(path).pixels.astype(F64), (0, 0, 1))[0], abs=0.05)


# --------------------------------------------------------------------------- tone mapping


def test_png_is_oiio_ociodisplay_of_the_linear_pixels(tmp_path):
    m = compile_paths([str(STDLIB / "glass.mat")]).program.materials[0]
    out = tmp_path / "g.png"
    px = pv.preview_to_file(m, str(out), pv.PreviewSettings(size=48, samples=1))
    spec, got = read(out)
    direct = oiio.ImageBufAlgo.ociodisplay(oiio.ImageBuf(np.ascontiguousarray(px, dtype=np.float32)),
                                           "sRGB - Display", "ACES 2.0 - SDR 100 nits (Rec.709)",
                                           fromspace="Linear Rec.709 (sRGB)", colorconfig="ocio://default")
    assert np.array_equal(got, np.asarray(direct.get_pixels(oiio.UINT8)).reshape(48, 48, -1)[..., :3])
    assert spec.get_string_attribute("matc:ocio_view") == "ACES 2.0 - SDR 100 nits (Rec.709)"
    assert spec.get_string_attribute("matc:ocio_config") == "ocio://default"
    assert px.max() > 1.0 and got.max() < 255        # highlights rolled off, not clipped


def test_the_default_configuration_goes_through_the_one_openimageio_keeps():
    """OpenImageIO's default configuration is not named to ociodisplay (a name
    opens it anew, and makes its processor, at each frame or band): the same
    bytes as naming it, for a view that rolls off and for Raw, NaN, the
    infinities and negatives included; any other configuration is named."""
    from matc.imageio import tonemap
    default = oiio.ColorConfig.default_colorconfig().configname()
    assert tonemap._named(default) == {}
    assert tonemap._named("ocio://studio-config-latest") == {"colorconfig": "ocio://studio-config-latest"} or \
        default == "ocio://studio-config-latest"
    px = np.random.default_rng(5).uniform(-1.0, 6.0, (9, 7, 3)).astype(np.float32)
    px[0, :3] = (np.nan, np.inf, -np.inf)
    for view in ("Raw", "ACES 2.0 - SDR 100 nits (Rec.709)"):
        direct = oiio.ImageBufAlgo.ociodisplay(oiio.ImageBuf(np.nan_to_num(px, nan=0.0)), "sRGB - Display", view,
                                               fromspace="Linear Rec.709 (sRGB)", colorconfig=default, nthreads=1)
        want = np.asarray(direct.get_pixels(oiio.UINT8)).reshape(9, 7, -1)[..., :3]
        assert np.array_equal(DisplayTransform(config=default, view=view).apply(px), want), view


def test_exposure_scales_the_linear_light_before_the_transform():
    px = np.linspace(0.0, 4.0, 3 * 64, dtype=np.float32).reshape(8, 8, 3)
    plain, brighter = DisplayTransform(), DisplayTransform(exposure=1.0)
    assert np.array_equal(brighter.apply(px), plain.apply(2.0 * px))
    assert brighter.metadata()["matc:exposure"] == "1"


def test_unknown_view_display_or_config_are_usage_errors_that_list_the_choices(tmp_path):
    with pytest.raises(MatcError) as e:
        DisplayTransform(view="Film").check()
    assert e.value.diagnostics[0].code == "E901" and "Un-tone-mapped" in e.value.diagnostics[0].message
    with pytest.raises(MatcError):
        DisplayTransform(display="Cinema").check()
    with pytest.raises(MatcError):
        DisplayTransform(config="ocio://no-such-config").check()
    out = tmp_path / "p.png"
    r = matc("preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "8", "--view", "Film", text=True)
    assert r.returncode == 2 and "[E901]" in r.stderr and "Traceback" not in r.stderr and not out.exists()


def test_a_studio_config_view_is_used_and_recorded(tmp_path):
    out = tmp_path / "p.png"
    r = matc("preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "16", "--samples", "1",
             "--ocio-config", "ocio://studio-config-latest", "--view", "Un-tone-mapped", "--exposure", "-1",
             text=True)
    assert r.returncode == 0, r.stderr
    spec, _ = read(out)
    assert spec.get_string_attribute("matc:ocio_config") == "ocio://studio-config-latest"
    assert spec.get_string_attribute("matc:ocio_view") == "Un-tone-mapped"
    assert spec.get_string_attribute("matc:exposure") == "-1"


# --------------------------------------------------------------------------- bad environments


#: command -> (argv before the environment, REFLECTS for a material that reads it, the output)
ENVIRONMENT_READERS = {
    "preview": (["preview", str(STDLIB / "plain_gray.mat"), "-o", "p.png", "--size", "8", "--samples", "1"],
                "p.png"),
    "bake": (["bake", "REFLECTS", "-o", "b.exr", "--size", "4", "-q"], "b.exr"),
    "bake-map": (["bake", "REFLECTS", "--map", "color", "--map", "albedo", "-o", "{map}.exr", "--size", "4", "-q"],
                 "color.exr"),
}


@pytest.mark.parametrize("command", list(ENVIRONMENT_READERS))
@pytest.mark.parametrize("case", ["missing", "garbage", "square", "nan"])
def test_bad_environment_images_are_diagnostics_and_write_nothing(tmp_path, case, command):
    """One check (evaluate.environment_problems) for the preview and every
    bake that reads the environment: a NaN texel used to make a third of a
    bake's values NaN, and a 2:1 image was not asked for."""
    env = tmp_path / "env.exr"
    if case == "garbage":
        env.write_bytes(b"not an image at all")
    elif case == "square":
        write_exr(env, np.ones((16, 16, 3)))
    elif case == "nan":
        px = np.ones((16, 32, 3))
        px[3, 4, 1] = np.nan
        write_exr(env, px)
    src = tmp_path / "r.mat"
    src.write_text("material r { output color(front: reflection()) }\n", encoding="utf-8")
    argv, out = ENVIRONMENT_READERS[command]
    argv = [str(src) if a == "REFLECTS" else a for a in argv]
    r = matc(*argv, "--environment", f"image:{env}", text=True, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "[E703]" in r.stderr and "Traceback" not in r.stderr
    assert {"square": "twice as wide", "nan": "NaN"}.get(case, "cannot") in r.stderr
    assert not (tmp_path / out).exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def write_big_exr(path, width, height):
    """A lat-long EXR of ``width`` x ``height`` half texels, a vertical ramp
    (a small file: zip takes its rows), written in bands, given as halves
    (the same texels; OpenImageIO then converts none of them)."""
    spec = oiio.ImageSpec(width, height, 3, "half")
    spec.attribute("compression", "zip")
    o = oiio.ImageOutput.create(str(path))
    assert o.open(str(path), spec)
    ramp = np.linspace(0.2, 1.0, height, dtype=np.float32).astype(np.float16)
    for y0 in range(0, height, 256):
        band = np.broadcast_to(ramp[y0:y0 + 256, None, None], (min(256, height - y0), width, 3))
        assert o.write_scanlines(y0, y0 + len(band), 0, np.ascontiguousarray(band))
    o.close()
    return str(path)


@pytest.mark.slow
def test_an_environment_above_the_limit_is_refused_before_its_pixels_are_read(tmp_path):
    # a 0.8 MB EXR of 16384 x 8192: its irradiance took 16 GiB, "internal error: MemoryError" under 2 GiB;
    # one row past the limit is refused the same way (and is a quarter of the texels to write here)
    from matc.limits import MAX_ENVIRONMENT_TEXELS
    width = 8192
    height = MAX_ENVIRONMENT_TEXELS // width + 1
    env = write_big_exr(tmp_path / "big.exr", width, height)
    out = tmp_path / "p.png"
    r = run_subprocess(["preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "8", "--samples", "1",
                        "--environment", f"image:{env}"], memory_bytes=2 << 30, timeout=120)
    err = r.err.decode()
    assert r.status == 2 and "[E703]" in err and f"{width}x{height}" in err and str(MAX_ENVIRONMENT_TEXELS) in err, err
    assert not out.exists()


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and /proc/self/status are Linux's")
@pytest.mark.slow
def test_a_large_environment_is_read_and_integrated_in_bands(tmp_path):
    # 4096 x 2048: the irradiance's terms over the whole image took some 100
    # bytes a texel (800 MiB) and the read held the image twice; now a band's
    from robust_support import BOUNDED_ENV, vm_peak
    small = write_big_exr(tmp_path / "small.exr", 64, 32)
    big = write_big_exr(tmp_path / "big.exr", 4096, 2048)

    def argv(env):
        return ["preview", str(STDLIB / "glass.mat"), "-o", str(tmp_path / "p.png"), "--size", "8",
                "--samples", "1", "--environment", f"image:{env}"]
    base = vm_peak(argv(small))
    r = run_subprocess(argv(big), memory_bytes=base + (320 << 20), env=BOUNDED_ENV, timeout=300)
    assert r.status == 0, r.err[-2000:]


def test_a_good_user_environment_changes_the_picture(tmp_path):
    env = write_exr(tmp_path / "red.exr", np.tile(np.array([1.0, 0.0, 0.0]), (16, 32, 1)))
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    for out, extra in ((a, ()), (b, ("--environment", env))):
        r = matc("preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "24", "--samples", "1", *extra,
                 text=True)
        assert r.returncode == 0, r.stderr
    _, pa = read(a)
    _, pb = read(b)
    r, c = world_to_pixel(-0.9, 0.0, 24)            # the rim reflects the environment at a grazing angle
    assert pb[r, c, 0] > pb[r, c, 2] and not np.array_equal(pa, pb)


def test_an_hdr_environment_and_the_studio_spelling_in_bake(tmp_path):
    hdr = tmp_path / "studio.hdr"
    buf = oiio.ImageBuf(np.ascontiguousarray(studio.studio_pixels()))
    assert buf.write(str(hdr))
    out = tmp_path / "p.png"
    r = matc("preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "16", "--samples", "1",
             "--environment", f"image:{hdr}", text=True)
    assert r.returncode == 0, r.stderr
    baked = tmp_path / "b.exr"
    src = tmp_path / "r.mat"
    src.write_text("material r { output color(front: reflection()) }\n", encoding="utf-8")
    r = matc("bake", str(src), "-o", str(baked), "--size", "4", "--environment", "studio", text=True)
    assert r.returncode == 0, r.stderr
    # head-on, the plane reflects the studio's zenith (behind the preview's camera): the room's ceiling-floor mix
    got = np.asarray(oiio.ImageBuf(str(baked)).getpixel(2, 2))
    assert 0.0 < got[0] < 1.0


@pytest.mark.slow
def test_pictures_do_not_depend_on_numpys_simd_loops(tmp_path):
    """The same environment look-ups and sRGB decoding, bit for bit, with
    numpy's CPU-specific loops (AVX2, AVX-512 ...) turned off: its float32
    atan2, asin and power differ in the last bit between them."""
    import os
    import subprocess
    import sys
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:                                  # numpy 1
        from numpy.core import _multiarray_umath as umath
    found = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]
    if not found:
        pytest.skip("numpy dispatches to no CPU-specific loops here")
    script = ("import hashlib, numpy as np\n"
              "from matc.run import preview as pv\n"
              "from matc.engines.evaluate import environment_along\n"
              "from matc.imageio.read import srgb_to_linear\n"
              "d = np.random.default_rng(5).normal(size=(200000, 3))\n"
              "d /= np.linalg.norm(d, axis=1, keepdims=True)\n"
              "env = environment_along(pv.preview_context(), d, np.float32)\n"
              "lin = srgb_to_linear(np.random.default_rng(6).random(200000, dtype=np.float32))\n"
              "print(hashlib.sha256(env.tobytes() + lin.tobytes()).hexdigest())\n")
    digests = []
    for extra in ({}, {"NPY_DISABLE_CPU_FEATURES": " ".join(found)}):
        env = {**os.environ, "PYTHONPATH": str(ROOT), **extra}
        r = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        digests.append(r.stdout.strip())
    assert digests[0] == digests[1]
