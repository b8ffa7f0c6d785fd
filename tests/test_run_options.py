"""Every option of a run means the same in each command that takes it: ``matc
bake``, ``bake --map`` (a texture set), ``matc preview``, ``matc bench`` and,
for the options a manifest takes, ``matc build`` (matc.run.inputs resolves the scene, the compile and the context once for all
of them).  One table: an option, a material, and what each command must show.

Divergences this table found (each fixed in matc.run.inputs):
* ``--alternative`` over a scene's choice: only ``bake`` applied it before the
  compile pruned by the scene, so ``bake --map`` and ``preview`` took the
  scene's path;
* ``--approx-error``: ``preview`` and ``bench`` had no such option, and the
  library's preview, sheet and bench ignored ContextOptions.approx_error;
* ``--alternative``: ``bench`` had no such option (it always ran both paths);
* the output guard: ``preview -o`` could overwrite a bitmap the material ships
  beside itself (bitmaps/N.png), which ``bake`` refused.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from cli_support import matc as run_matc

ALT = "material m { output color(front: alternative(rgb(1, 0, 0), rgb(0, 0, 1))) }\n"
LAYER = 'material m { output color(front: geometry("a", "a", "a")) }\n'
LIT = "material m { output color(front: rgb(1, 0, 0) * light()) }\n"
TIMED = 'material m { output color(front: rgb(1, 0, 0) * animation("t")) }\n'
APPROX = 'material m {\n    u = geometry("map_u", "map_u", "map_u")\n    output color(front: clamp(sin(u * 6), 0, 1))\n}\n'
SCENE_B = '{"alternative": "b"}'
TWO = "material red { output color(front: rgb(1, 0, 0)) }\nmaterial blue { output color(front: rgb(0, 0, 1)) }\n"
LABELS = "material m {\n    output color(front: rgb(1, 0, 0))\n    output other(front: rgb(0, 0, 1))\n}\n"
SIDES = "material m { output color(front: rgb(1, 0, 0), back: rgb(0, 0, 1)) }\n"
BITMAP = 'material m { output color(texture(4, geometry("map_u", "map_v"))) }\n'

COMMANDS = ("bake", "set", "preview", "bench")

# The options a build target takes, as its manifest spells them (matc-build(1)).
BUILD_KEYS = {"--alternative": "alternative", "--scene": "scene", "--light": "lights", "--environment": "environment",
              "--time": "time", "--layer": "layers", "--bitmap": "bitmaps", "--side": "side", "-m": "materials",
              "--label": "maps"}
#: The keys that are lists in a manifest, and those that replace the target's own (the rest are added).
LISTS = ("lights", "layers", "bitmaps", "materials", "maps")
TARGET = {"sources": ["m.mat"], "maps": ["color"], "sizes": ["4"], "formats": ["exr"], "samples": 1}


def _args(command: str, tmp, options: list) -> list:
    if command == "bake":
        return ["bake", "m.mat", "-o", "out.exr", "--size", "4", "--samples", "1"]
    if command == "set":        # a label is a map of the set (its --label is a single bake's)
        maps = [] if "--label" in options else ["--map", "color"]
        return ["bake", "m.mat", *maps, "-o", "out_{map}.exr", "--size", "4", "--samples", "1"]
    if command == "preview":
        return ["preview", "m.mat", "-o", "out.exr", "--size", "16", "--samples", "1"]
    return ["bench", "m.mat", "--sizes", "8", "--samples", "1", "--precision", "float32", "--memory", "off",
            "--target", "8", "-f", "json"]


def _build(tmp, options: list):
    """``matc build`` of one target with ``options`` (command-line pairs) as its manifest keys."""
    keys, given = dict(TARGET), set()
    for flag, value in zip(options[::2], options[1::2]):
        key = BUILD_KEYS[flag]
        value = float(value) if key == "time" else value
        if key in LISTS:
            keys[key] = (keys.get(key, []) if key in given else []) + [value]
        else:
            keys[key] = value
        given.add(key)
    lines = "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
    (tmp / "matc.toml").write_text('[build]\nout = "out.{ext}"\n[[build.target]]\n' + lines)
    return run_matc("build", cwd=tmp, text=True)


def _pixel(command: str, tmp, options: tuple = ()) -> np.ndarray:
    """The colour the command made: a bake's first pixel, the preview's centre."""
    import OpenImageIO as oiio
    mapped = options[options.index("--label") + 1] if "--label" in options else "color"
    path = tmp / (f"out_{mapped}.exr" if command == "set" else "out.exr")
    px = oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)
    return px[px.shape[0] // 2, px.shape[1] // 2, :3] if command == "preview" else px[0, 0, :3]


def run(command: str, tmp, material: str, *options: str, files: dict = {}):
    (tmp / "m.mat").write_text(material)
    for name, text in files.items():
        (tmp / name).write_text(text)
    if command == "build":
        return _build(tmp, list(options))
    if command == "set" and "--label" in options:
        at = options.index("--label")
        options = (*options[:at], "--map", *options[at + 1:])
    return run_matc(*_args(command, tmp, list(options)), *options, cwd=tmp, text=True)


def _dominant(px) -> str:
    return "black" if max(px) < 1e-6 else "rgb"[int(np.argmax(px))]


def _bench_shows(report: dict, key: str):
    """What bench's JSON report says of ``key``: the alternatives its rows ran, or a field of the report."""
    return {row["alternative"] for row in report["rows"]} if key == "alternative" else report[key]


# option -> (material, its arguments, extra files, what the pixels show, (what bench's report shows of a
# key, the value)); commands that do not take the option are left out (preview has no --side: it draws both)
TABLE = {
    "--alternative over the scene's choice": (ALT, ["--scene", "s.json", "--alternative", "a"], {"s.json": SCENE_B},
                                              "r", ("alternative", {"a"})),
    "--alternative without a scene": (ALT, ["--alternative", "b"], {}, "b", ("alternative", {"b"})),
    "the scene's alternative": (ALT, ["--scene", "s.json"], {"s.json": SCENE_B}, "b", None),
    "--light and --environment": (LIT, ["--light", "none", "--environment", "uniform:0,0,0"], {}, "black", None),
    "--light": (LIT, ["--light", "directional:0,0,1:0,1,0", "--environment", "uniform:0,0,0"], {}, "black", None),
    "--time": (TIMED, ["--time", "0"], {}, "black", None),
    "-m": (TWO, ["-m", "blue"], {}, "b", ("material", "blue")),
    "--label": (LABELS, ["--label", "other"], {}, "b", ("output", "other")),
    "--side": (SIDES, ["--side", "back"], {}, "b", ("side", "back")),
}
TAKES = {"--side": ("bake", "set", "bench", "build")}


@pytest.mark.parametrize("command", (*COMMANDS, "build"))
@pytest.mark.parametrize("option", TABLE)
def test_an_option_means_the_same_in_every_command(tmp_path, option, command):
    material, options, files, shows, bench_shows = TABLE[option]
    if command not in TAKES.get(option, (command,)):
        pytest.skip(f"matc {command} has no {option}")
    if command == "bench" and bench_shows is None:
        pytest.skip("bench reports errors, not pixels: nothing of this option to see")
    r = run(command, tmp_path, material, *options, files=files)
    assert r.returncode == 0, r.stderr
    if command == "bench":
        assert _bench_shows(json.loads(r.stdout), bench_shows[0]) == bench_shows[1]
    else:
        assert _dominant(_pixel(command, tmp_path, tuple(options))) == shows


@pytest.mark.parametrize("command", (*COMMANDS, "build"))
def test_a_layer_option_gives_every_command_what_it_reads(tmp_path, command):
    lacking = run(command, tmp_path, LAYER)
    assert lacking.returncode == 1 and "[E700]" in lacking.stderr
    given = run(command, tmp_path, LAYER, "--layer", "a=0.25")
    assert given.returncode == 0, given.stderr
    if command != "bench":
        assert _pixel(command, tmp_path) == pytest.approx([0.25] * 3, abs=1e-3)


@pytest.mark.parametrize("command", (*COMMANDS, "build"))
def test_a_bitmap_option_gives_every_command_its_image(tmp_path, command):
    import OpenImageIO as oiio
    oiio.ImageBuf(np.full((2, 2, 3), [0.0, 0.0, 1.0], dtype=np.float32)).write(str(tmp_path / "blue.exr"))
    lacking = run(command, tmp_path, BITMAP)
    assert lacking.returncode == 1 and "bitmap node 4" in lacking.stderr and "[E700]" in lacking.stderr
    given = run(command, tmp_path, BITMAP, "--bitmap", "4=blue.exr")
    assert given.returncode == 0, given.stderr
    if command != "bench":
        assert _dominant(_pixel(command, tmp_path)) == "b"


@pytest.mark.parametrize("command", COMMANDS)
def test_an_input_format_option_reads_the_file_as_it_says(tmp_path, command):
    import matc
    graph = matc.compile(matc.Source(TWO, "two.mat"), target="json", materials=["blue"]).output.decode()
    as_source = run(command, tmp_path, graph, "--input-format", "mat")     # m.mat holds a JSON graph
    assert as_source.returncode == 1 and "error:" in as_source.stderr
    r = run(command, tmp_path, graph, "--input-format", "json")
    assert r.returncode == 0, r.stderr
    if command == "bench":
        assert json.loads(r.stdout)["material"] == "blue"
    else:
        assert _dominant(_pixel(command, tmp_path)) == "b"


@pytest.mark.parametrize("command", COMMANDS)
def test_approx_error_reaches_every_compile(tmp_path, command):
    r = run(command, tmp_path, APPROX, "--approx-error", "1/2")
    assert r.returncode == 0, r.stderr
    assert "(target 0.5) [N121]" in r.stderr


@pytest.mark.parametrize("command", COMMANDS)
def test_an_environment_image_nothing_can_use_is_refused_by_every_command(tmp_path, command):
    import OpenImageIO as oiio
    env = np.ones((5, 7, 3), dtype=np.float32)          # not latitude-longitude (2:1)
    oiio.ImageBuf(env).write(str(tmp_path / "env.exr"))
    r = run(command, tmp_path, LIT, "--environment", "image:env.exr")
    assert r.returncode == 2 and "[E703]" in r.stderr and "env.exr" in r.stderr


@pytest.mark.parametrize("command", ("bake", "set", "preview"))
def test_no_command_writes_over_a_bitmap_the_material_ships(tmp_path, command):
    import OpenImageIO as oiio
    (tmp_path / "bitmaps").mkdir()
    shipped = tmp_path / "bitmaps" / "4.exr"
    oiio.ImageBuf(np.full((2, 2, 3), 0.5, dtype=np.float32)).write(str(shipped))
    before = shipped.read_bytes()
    (tmp_path / "m.mat").write_text('material m { output color(texture(4, geometry("map_u", "map_v"))) }\n')
    out = ["-o", "bitmaps/4.exr"] if command != "set" else ["-o", "bitmaps/4.exr", "--map", "color"]
    args = {"bake": ["bake", "m.mat", "--size", "4"], "set": ["bake", "m.mat", "--size", "4"],
            "preview": ["preview", "m.mat", "--size", "16"]}[command]
    r = run_matc(*args, *out, cwd=tmp_path, text=True)
    assert r.returncode == 2 and "[E900]" in r.stderr, r.stderr
    assert shipped.read_bytes() == before


# --------------------------------------------------------------------------- a single bake is a set of one map

NOISY = """material m {
    uv = geometry("map_u", "map_v", "")
    n = noise(perlin, uv * 4)
    c = ramp(n, channel: red, mode: smooth) {
        0.0: rgb(0.1, 0.2, 0.3)
        1.0: rgb(0.9, 0.6, 0.3)
    }
    output color(front: c * light(), back: c * rgb(0.5, 1, 1))
    output displacement(front: n * 0.05)
}
"""

# a bake option -> (the single bake's arguments, the set's, the file kind): the same pixels either way
BAKE_OPTIONS = {
    "--engine numpy": (["--engine", "numpy"], ["--engine", "numpy"], "exr"),
    "--engine gl": (["--engine", "gl"], ["--engine", "gl"], "exr"),
    "--engine gl, 4 samples": (["--engine", "gl", "--samples", "4"], ["--engine", "gl", "--samples", "4"], "exr"),
    "--engine wgpu": (["--engine", "wgpu"], ["--engine", "wgpu"], "exr"),
    "--engine auto at 256x256": (["--size", "256"], ["--size", "256"], "exr"),
    "--samples auto": (["--samples", "auto"], ["--samples", "auto"], "png"),
    "--tileable": (["--tileable"], ["--tileable"], "exr"),
    "--side back": (["--side", "back"], ["--side", "back"], "exr"),
    "--precision float64": (["--precision", "float64", "--pixel-type", "float"],
                            ["--precision", "float64", "--pixel-type", "float"], "exr"),
    "--mipmap": (["--mipmap"], ["--mipmap"], "exr"),
    ".tx": ([], [], "tx"),
    "--normal and --view": (["--normal", "0,1,1", "--view", "1,0,1"], ["--normal", "0,1,1", "--view", "1,0,1"], "exr"),
    "--label albedo / --map albedo": (["--label", "albedo"], ["--map", "albedo"], "exr"),
    "--label roughness / --map roughness": (["--label", "roughness"], ["--map", "roughness"], "png"),
    "--label displacement / --map displacement": (["--label", "displacement", "--pixel-type", "float"],
                                                  ["--map", "displacement", "--pixel-type", "float"], "exr"),
}


def _read(path):
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    said = json.loads(spec.getattribute("ImageDescription") or "{}")     # TIFF and .tx keep them there
    return buf.get_pixels(oiio.FLOAT), {k: v for k, v in {**{a.name: a.value for a in spec.extra_attribs},
                                                           **said}.items() if k.startswith("matc:")}


def _marked(option: str):
    """``option``, marked with the engine it needs (a tier can leave it out)."""
    one = BAKE_OPTIONS[option][0]
    return pytest.param(option, marks=[getattr(pytest.mark, e) for e in ("gl", "wgpu") if e in one])


@pytest.mark.parametrize("option", [_marked(o) for o in BAKE_OPTIONS])
def test_a_bake_option_means_the_same_for_a_single_bake_and_a_set(tmp_path, option):
    """``matc bake -o F`` is a texture set of one map: every bake option gives the file of
    ``bake --map`` to the pixel, on every engine (a set once refused --engine gl, and a
    single bake every map but the output labels)."""
    one, many, kind = BAKE_OPTIONS[option]
    if "gl" in one:
        from matc.engines.gl_compute import gl_refusal
        if gl_refusal() is not None:
            pytest.skip(gl_refusal())
    if "wgpu" in one:
        from wgsl_support import require_wgpu
        require_wgpu()
    (tmp_path / "m.mat").write_text(NOISY)
    size = [] if "--size" in one else ["--size", "8"]
    samples = [] if "--samples" in one else ["--samples", "1"]
    single = run_matc("bake", "m.mat", "-o", f"one.{kind}", *size, *samples, *one, cwd=tmp_path, text=True)
    assert single.returncode == 0, single.stderr
    mapped = many[many.index("--map") + 1] if "--map" in many else "color"
    extra = [] if "--map" in many else ["--map", "color"]
    aset = run_matc("bake", "m.mat", "-o", f"set_{{map}}.{kind}", *size, *samples, *extra, *many, cwd=tmp_path,
                    text=True)
    assert aset.returncode == 0, aset.stderr
    (px, meta), (set_px, set_meta) = _read(tmp_path / f"one.{kind}"), _read(tmp_path / f"set_{mapped}.{kind}")
    assert np.array_equal(px, set_px, equal_nan=True)
    assert "matc:map" not in meta and set_meta["matc:map"] == mapped        # a single file as it always was
    assert meta["matc:engine"].split()[0] == set_meta["matc:engine"].split()[0]
    assert meta["matc:settings"] == set_meta["matc:settings"]
