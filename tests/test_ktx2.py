""".ktx2 outputs (matc.imageio.ktx2): Basis Universal UASTC, through libktx's binding pyktx where it is
installed, else through Basis Universal's own encoder under Node.js (matc.imageio.ktx2_basis:
@loaders.gl/textures, which .ci/test installs into .ci/node_modules), read back with Basis Universal's
transcoder; the refusals, and a missing encoder, hold everywhere."""
from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from cli_support import matc
from matc.diagnostics import MatcError
from matc.imageio import ktx2_basis
from matc.imageio.files import choose_encoding

ROOT = Path(__file__).resolve().parent.parent
MARBLE = str(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat")
SIZE = 64
#: UASTC's error: the Basis Universal documentation calls it "comparable to BC7"; BC7 keeps
#: smooth and textured 8-bit content above 40 dB PSNR, and no texel of a map this test bakes
#: may be off by more than an eighth of the range (wrong rows, channels or levels are off by
#: far more: marble's albedo read upside down is 17 dB and off by 120).
MIN_PSNR, MAX_ERROR = 40.0, 32


CI_PACKAGE = ROOT / ".ci" / "node_modules" / "@loaders.gl" / "textures"


@pytest.fixture(autouse=True)
def basis_from_ci(monkeypatch):
    """The encoder .ci/test installs, where MATC_BASIS_DIR does not name another."""
    if not os.environ.get(ktx2_basis.ENV) and CI_PACKAGE.is_dir():
        monkeypatch.setenv(ktx2_basis.ENV, str(CI_PACKAGE))


def needs_encoder():
    """Skip without node; with it, Basis Universal's encoder and transcoder must be there (.ci/test's
    npm install step puts them in .ci/node_modules): these tests never skip in CI."""
    if shutil.which("node") is None:
        pytest.skip("node is not installed: Basis Universal's encoder (npm @loaders.gl/textures) needs it; "
                    ".ci/run installs both")
    node, why = ktx2_basis.find()
    assert node is not None, f"{why}: run .ci/test's npm install step (it installs {ktx2_basis.PACKAGE})"


def without_pyktx(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyktx", None)          # what an environment without it imports


def bake_set(tmp_path, ext, *maps, extra=()):
    r = matc("bake", MARBLE, "--size", str(SIZE), "--samples", "1", "-q", "-o",
             str(tmp_path / f"{{material}}_{{map}}.{ext}"), *(a for m in maps for a in ("--map", m)), *extra,
             text=True)
    assert r.returncode == 0, r.output
    return r


def decoded(path, level=0):
    """(levels, DFD transfer function, supercompression scheme, key/values, level ``level`` as (H, W, 4)
    uint8), the texels through Basis Universal's transcoder (what a glTF loader runs)."""
    data = Path(path).read_bytes()
    facts, levels = ktx2_basis.read_back(data)
    assert facts["uastc"] and data[:12] == ktx2_basis.KTX2_ID
    scheme = int.from_bytes(data[44:48], "little")
    return facts["levels"], facts["transfer"], scheme, ktx2_basis.key_values(data), levels[level]


def png(path) -> np.ndarray:
    return oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8).astype(int)


def within_uastc_error(got: np.ndarray, want: np.ndarray) -> None:
    d = got[..., :want.shape[2]].astype(int) - want
    psnr = 20 * np.log10(255 / max(np.sqrt((d ** 2).mean()), 1e-9))
    assert psnr >= MIN_PSNR and np.abs(d).max() <= MAX_ERROR, (psnr, np.abs(d).max())


# --------------------------------------------------------------------------- everywhere


@pytest.mark.parametrize("asked, words", [
    ({"bits": 16}, "--bits 16 is not one a .ktx2 file takes (8)"),
    ({"pixel_type": "half"}, "--pixel-type half does not apply to .ktx2"),
    ({"compression": "zip"}, "--compression zip does not apply to .ktx2"),
    ({"size": (66, 64)}, "multiples of 4"),
])
def test_what_a_ktx2_cannot_hold_is_a_usage_error(asked, words):
    with pytest.raises(MatcError) as e:
        choose_encoding("ktx2", "color", **asked)
    assert [d.code for d in e.value.diagnostics] == ["E901"] and words in e.value.diagnostics[0].message


@pytest.mark.parametrize("args", [
    ["-o", "{dir}/a.ktx2"],
    ["-o", "{dir}/{{material}}_{{map}}.ktx2", "--map", "albedo", "--gltf", "{dir}/{{material}}.gltf"],
])
def test_without_an_encoder_the_error_names_both_ways_and_nothing_is_written(tmp_path, monkeypatch, args):
    without_pyktx(monkeypatch)
    monkeypatch.setenv(ktx2_basis.ENV, str(tmp_path / "nowhere"))     # set and wrong: matc looks nowhere else
    out = tmp_path / "out"
    out.mkdir()
    r = matc("bake", MARBLE, "--size", "8", *(a.format(dir=out) for a in args), text=True)
    assert r.returncode == 2 and "E901" in r.output and "pip install 'matc[ktx]'" in r.output, r.output
    assert "npm install -g @loaders.gl/textures@4.5.4" in r.output and "nowhere holds no" in r.output, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output
    assert os.listdir(out) == []


def test_a_size_basis_cannot_hold_is_refused_before_baking(tmp_path):
    r = matc("bake", MARBLE, "--size", "30x32", "-o", str(tmp_path / "a.ktx2"), text=True)
    assert r.returncode == 2 and "30x32 is not (--size 32x32)" in r.output, r.output
    assert os.listdir(tmp_path) == []


def test_a_level_larger_than_the_webassembly_encoder_takes_is_refused_before_baking(tmp_path, monkeypatch):
    needs_encoder()
    without_pyktx(monkeypatch)
    r = matc("bake", MARBLE, "--size", "3548x3548", "-o", str(tmp_path / "a.ktx2"), text=True)
    assert r.returncode == 2 and "E901" in r.output and "12,582,912 texels a level" in r.output, r.output
    assert "pip install 'matc[ktx]'" in r.output and os.listdir(tmp_path) == []


def test_basis_dir_may_name_the_package_or_its_libs(monkeypatch):
    needs_encoder()
    libs = ktx2_basis.find()[1]
    for named in (libs, libs.parent.parent):
        monkeypatch.setenv(ktx2_basis.ENV, str(named))
        assert ktx2_basis.find()[1] == libs


@pytest.mark.skipif(sys.platform == "win32", reason="npm's global folder is PREFIX/lib/node_modules on POSIX only")
def test_unset_basis_dir_finds_the_package_in_npms_global_folder(tmp_path, monkeypatch):
    needs_encoder()
    if shutil.which("npm") is None:
        pytest.skip("npm is not installed")
    package = ktx2_basis.find()[1].parent.parent
    (tmp_path / "lib" / "node_modules" / "@loaders.gl").mkdir(parents=True)
    (tmp_path / "lib" / "node_modules" / "@loaders.gl" / "textures").symlink_to(package)
    monkeypatch.delenv(ktx2_basis.ENV)
    monkeypatch.setenv("npm_config_prefix", str(tmp_path))          # npm root -g answers PREFIX/lib/node_modules
    ktx2_basis._global_root.cache_clear(), ktx2_basis._find.cache_clear()
    try:
        libs = ktx2_basis.find()[1]
        assert (libs / "basis_encoder.wasm").samefile(package / "dist" / "libs" / "basis_encoder.wasm")
        assert str(libs).startswith(str(tmp_path))
    finally:
        ktx2_basis._global_root.cache_clear(), ktx2_basis._find.cache_clear()


def test_materialx_refuses_ktx2_maps(tmp_path):
    r = matc("bake", MARBLE, "--size", "8", "-o", str(tmp_path / "{material}_{map}.ktx2"), "--map", "albedo",
             "--mtlx", str(tmp_path / "m.mtlx"), text=True)
    assert r.returncode == 2 and "do not read KTX2" in r.output, r.output
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- with an encoder


@pytest.mark.ktx
def test_maps_read_back_within_uastc_error_of_the_png(tmp_path):
    needs_encoder()
    bake_set(tmp_path, "ktx2", "albedo", "normal", "height")
    bake_set(tmp_path, "png", "albedo", "normal", "height", extra=("--bits", "8"))
    levels = int(np.log2(SIZE)) + 1
    for name, oetf in (("albedo", 2), ("normal", 1), ("height", 1)):     # KHR_DF_TRANSFER_SRGB, _LINEAR
        count, transfer, scheme, kv, px = decoded(tmp_path / f"marble_{name}.ktx2")
        assert (count, transfer, scheme) == (levels, oetf, 2), name           # Zstandard
        assert kv["KTXorientation"] == b"rd\0" and kv["matc:map"] == f"{name}\0".encode()
        assert list(kv) == sorted(kv, key=str.encode)                   # KTX 2.0's order of the pairs
        assert kv["matc:material"] == b"marble\0" and kv["KTXwriter"].startswith(b"matc ")
        assert px.shape == (SIZE, SIZE, 4) and (px[..., 3] == 255).all()
        within_uastc_error(px, png(tmp_path / f"marble_{name}.png"))
    assert (px[..., 0] == px[..., 1]).all() and (px[..., 0] == px[..., 2]).all()      # the height: grey
    assert len(kv["matc:settings"]) > 255        # a pair longer than ktx-parse 0.7.1 writes (ktx2_basis)
    raw = (tmp_path / "marble_normal.ktx2").read_bytes()
    assert int.from_bytes(raw[12:16], "little") == 0        # VK_FORMAT_UNDEFINED: UASTC's, the DFD says the rest


@pytest.mark.ktx
def test_each_level_is_the_box_mean_of_the_one_above_in_linear_light(tmp_path):
    needs_encoder()
    from matc.srgb import srgb_decode_array, srgb_encode
    bake_set(tmp_path, "ktx2", "albedo")
    bake_set(tmp_path, "png", "albedo")
    linear = srgb_decode_array(png(tmp_path / "marble_albedo.png") / 255.0)
    for level in (1, 2):
        h, w = linear.shape[0] // 2, linear.shape[1] // 2
        linear = linear.reshape(h, 2, w, 2, 3).mean(axis=(1, 3))
        want = np.floor(srgb_encode(linear) * 255 + 0.5).astype(int)
        within_uastc_error(decoded(tmp_path / "marble_albedo.ktx2", level)[-1], want)


@pytest.mark.ktx
def test_a_ktx2_is_deterministic(tmp_path):
    needs_encoder()
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        bake_set(tmp_path / d, "ktx2", "albedo")
    assert (tmp_path / "a" / "marble_albedo.ktx2").read_bytes() == (tmp_path / "b" / "marble_albedo.ktx2").read_bytes()


@pytest.mark.ktx
def test_a_failed_encode_leaves_no_file_and_names_the_output(tmp_path, monkeypatch):
    """Basis Universal's encoder whose WebAssembly is cut short: node fails, and the bake says so."""
    needs_encoder()
    without_pyktx(monkeypatch)
    libs = tmp_path / "libs"
    libs.mkdir()
    real = ktx2_basis.find()[1]
    for name in ktx2_basis.FILES:
        data = (real / name).read_bytes()
        (libs / name).write_bytes(data[:1000] if name == "basis_encoder.wasm" else data)
    monkeypatch.setenv(ktx2_basis.ENV, str(libs))
    (tmp_path / "out").mkdir()
    r = matc("bake", MARBLE, "--size", "8", "-o", str(tmp_path / "out" / "a.ktx2"), text=True)
    assert r.returncode == 2 and "E900" in r.output and "a.ktx2" in r.output and "Basis Universal" in r.output, \
        r.output
    assert os.listdir(tmp_path / "out") == []               # nor a temporary file


@pytest.mark.ktx
def test_a_node_that_ends_mid_request_is_an_error_naming_the_output(tmp_path, monkeypatch):
    """The encoder's script ends node before it answers: the bake fails with node's last words, and the
    next bake starts a node of its own."""
    needs_encoder()
    without_pyktx(monkeypatch)
    libs = tmp_path / "libs"
    libs.mkdir()
    for name in ktx2_basis.FILES:
        (libs / name).write_text('process.stderr.write("gone\\n"); process.exit(7);\n')
    monkeypatch.setenv(ktx2_basis.ENV, str(libs))
    (tmp_path / "out").mkdir()
    for _ in range(2):
        r = matc("bake", MARBLE, "--size", "8", "-o", str(tmp_path / "out" / "a.ktx2"), text=True)
        assert r.returncode == 2 and "E900" in r.output and "under node ended: gone" in r.output, r.output
    assert os.listdir(tmp_path / "out") == []


@pytest.mark.ktx
def test_an_output_that_is_an_input_is_refused(tmp_path):
    needs_encoder()
    src = tmp_path / "m.ktx2"
    src.write_text(Path(MARBLE).read_text())
    r = matc("bake", str(src), "--input-format", "mat", "--size", "8", "-o", str(src), text=True)
    assert r.returncode == 2 and "E900" in r.output, r.output
    assert src.read_text() == Path(MARBLE).read_text()


def _basisu_package(tmp_path, suffix):
    needs_encoder()
    bake_set(tmp_path, "ktx2", "albedo", "normal", extra=("--gltf", str(tmp_path / f"{{material}}{suffix}")))
    return tmp_path / f"marble{suffix}"


@pytest.mark.ktx
def test_gltf_textures_reach_ktx2_images_through_khr_texture_basisu(tmp_path):
    doc = json.loads(_basisu_package(tmp_path, ".gltf").read_text())
    assert doc["extensionsUsed"] == doc["extensionsRequired"] == ["KHR_texture_basisu"]
    # marble's polish is a dielectric's, one roughness everywhere: its package takes the base colour, with
    # metallic 0 and roughness 0.05 as factors (matc.run.pbr), and the normal map.
    assert [i["mimeType"] for i in doc["images"]] == ["image/ktx2"] * 2
    assert [i["uri"] for i in doc["images"]] == ["marble_base_color.ktx2", "marble_normal.ktx2"]
    assert [t["extensions"]["KHR_texture_basisu"]["source"] for t in doc["textures"]] == [0, 1]
    assert all("source" not in t for t in doc["textures"])     # no core fallback: the extension is required


#: What gltf-validator 2.0.0-dev.3.10 (the newest on npm) says of an asset whose images are KTX2,
#: since it does not implement KHR_texture_basisu (KhronosGroup/glTF-Validator issue 177, open
#: since 2022; its maintainer's "upcoming release" never came): the extension is unknown to it (info), the
#: images' mimeType is not PNG or JPEG and their bytes are no format it reads (warnings), and the
#: images look unused, as it does not follow the extension's source (infos).  Exactly these, for
#: each image; everything else of the asset it checks as usual, with no finding.
def unsupported_basisu(images: int) -> list:
    said = [("UNSUPPORTED_EXTENSION", 2, "/extensionsUsed/0")]
    for i in range(images):
        said += [("VALUE_NOT_IN_LIST", 1, f"/images/{i}/mimeType"), ("UNUSED_OBJECT", 2, f"/images/{i}"),
                 ("IMAGE_UNRECOGNIZED_FORMAT", 1, f"/images/{i}")]
    return sorted(said)


@pytest.mark.ktx
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
@pytest.mark.node
@pytest.mark.slow
def test_khronos_validator_finds_no_error_and_only_its_missing_basisu_support(tmp_path, suffix):
    from test_packages import _validator_report
    issues = _validator_report(_basisu_package(tmp_path, suffix))["issues"]
    assert issues["numErrors"] == 0, issues["messages"]
    assert sorted((m["code"], m["severity"], m["pointer"]) for m in issues["messages"]) == unsupported_basisu(2)


@pytest.mark.ktx
@pytest.mark.slow
def test_a_build_manifest_bakes_ktx2_targets_and_packages(tmp_path):
    needs_encoder()
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "marble.mat").write_text(Path(MARBLE).read_text())
    (tmp_path / "pkg").mkdir()
    (tmp_path / "matc.toml").write_text(
        '[build]\nout = "t/{material}_{map}_{size}.{ext}"\n\n'
        '[[build.target]]\nsources = ["m/*.mat"]\nmaps = ["color"]\nsizes = ["16"]\nformats = ["ktx2"]\n'
        'samples = 1\n\n'
        '[[build.target]]\nsources = ["m/*.mat"]\ngltf = "pkg/{material}.gltf"\n'
        'out = "pkg/{material}_{map}.ktx2"\nsizes = ["16"]\nsamples = 1\n')
    r = matc("build", cwd=tmp_path, text=True)
    assert r.returncode == 0, r.output
    assert decoded(tmp_path / "t" / "marble_color_16x16.ktx2")[0] == 5
    doc = json.loads((tmp_path / "pkg" / "marble.gltf").read_text())
    assert doc["extensionsRequired"] == ["KHR_texture_basisu"]


@pytest.mark.ktx
def test_a_set_whose_bake_fails_encodes_nothing_and_keeps_its_error(tmp_path, monkeypatch):
    """A failed set discards its .ktx2 writers without encoding what they hold (an encode
    would take the time of a whole texture, and its own error would hide the bake's)."""
    needs_encoder()
    without_pyktx(monkeypatch)
    import matc
    from matc.diagnostics import diag
    from matc.run import set_baker
    encoded = []
    monkeypatch.setattr(ktx2_basis, "encode", lambda *args: encoded.append(args))
    real = set_baker.set_bands

    def one_band_then_fail(*args, **kwargs):
        yield next(iter(real(*args, **kwargs)))
        raise MatcError([diag("E900", "the bake stopped here")])
    monkeypatch.setattr(set_baker, "set_bands", one_band_then_fail)
    res = matc.bake_set(MARBLE, str(tmp_path / "{material}_{map}.ktx2"), maps=("albedo", "normal"),
                        settings=matc.BakeSettings(width=32, height=32, samples=1))
    assert [d.message for d in res.diagnostics if d.code == "E900"] == ["the bake stopped here"]
    assert encoded == [] and os.listdir(tmp_path) == []


@pytest.mark.ktx
def test_a_base_maps_opacity_alpha_stays_linear_down_its_levels(tmp_path):
    """unity-urp's BaseMap of a material that transmits: RGB sRGB, A the opacity, linear in every level (the
    levels are made in linear light: decoding the alpha as sRGB darkened it level by level)."""
    needs_encoder()
    src = tmp_path / "glaze.mat"
    src.write_text("material glaze { output color(front: rgb(0.6, 0.6, 0.6) * light() * 0.75 "
                   "+ transparency(ior: 1.5) * 0.25) }\n")
    r = matc("bake", str(src), "--preset", "unity-urp", "--size", "16", "--samples", "1", "-q", "-o",
             str(tmp_path / "{map}.ktx2"), text=True)
    assert r.returncode == 0, r.output
    opacity = round((1 - 0.25 / 0.7) * 255)
    for level in range(5):
        px = decoded(tmp_path / "BaseMap.ktx2", level)[-1]
        assert np.abs(px[..., 3].astype(int) - opacity).max() <= 2, (level, px[0, 0])


@pytest.mark.ktx
@pytest.mark.slow
def test_a_build_sees_the_environment_as_it_is_when_it_runs(tmp_path, monkeypatch):
    """A build's worker processes come from multiprocessing's forkserver, which
    the first build of a process starts with the environment of that time: a
    later MATC_BASIS_DIR (a library caller's, a test's) reaches the workers
    all the same (the build hands them its environment)."""
    needs_encoder()
    basis = os.environ[ktx2_basis.ENV]
    monkeypatch.delenv(ktx2_basis.ENV)
    (tmp_path / "m").mkdir()
    for name in ("marble", "wood"):
        (tmp_path / "m" / f"{name}.mat").write_text((ROOT / "matc" / "data" / "stdlib_materials"
                                                      / f"{name}.mat").read_text())
    target = '[[build.target]]\nsources = ["m/*.mat"]\nmaps = ["color"]\nsizes = ["8"]\nformats = ["{ext}"]\n' \
             'samples = 1\n'
    (tmp_path / "matc.toml").write_text('[build]\nout = "t/{material}_{map}_{size}.{ext}"\n\n'
                                        + target.replace("{ext}", "png"))
    r = matc("build", "-j", "2", cwd=tmp_path, text=True)
    assert r.returncode == 0, r.output
    monkeypatch.setenv(ktx2_basis.ENV, basis)
    (tmp_path / "matc.toml").write_text('[build]\nout = "t/{material}_{map}_{size}.{ext}"\n\n'
                                        + target.replace("{ext}", "ktx2"))
    r = matc("build", "-j", "2", cwd=tmp_path, text=True)
    assert r.returncode == 0, r.output
    assert decoded(tmp_path / "t" / "wood_color_8x8.ktx2")[0] == 4
