"""One name per meaning across commands: -o/--output is the file to write,
--label the output label, --format the report's format, WxH the size of an
image; old names still work, with a warning.  And output bytes never depend
on how an input's path was spelled."""
from __future__ import annotations

import json
from pathlib import Path

import click
import pytest

from cli_support import matc
from matc.cli import cli
from matc.commands.options import Renamed, rewrite_renamed

ROOT = Path(__file__).resolve().parent.parent
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
RED = "material red { output color(front: rgb(1, 0, 0)) output displacement(front: 0.5) }\n"


def _command(name: str) -> click.Command:
    return cli.get_command(None, name)


def _options(name: str) -> dict[str, click.Option]:
    command = _command(name)
    return {opt: p for p in command.params if isinstance(p, click.Option) for opt in p.opts + p.secondary_opts}


@pytest.mark.parametrize("name", ["compile", "lint", "import", "bake", "preview"])
def test_dash_o_and_output_name_the_file_to_write(name):
    opts = _options(name)
    assert opts["-o"] is opts["--output"]
    assert isinstance(opts["-o"].type, click.Path)


@pytest.mark.parametrize("name", ["bake", "preview", "bench"])
def test_the_output_label_is_label(name):
    opts = _options(name)
    assert opts["--label"].default == "color"
    assert "--out" not in opts and ("--output" not in opts or isinstance(opts["--output"].type, click.Path))


@pytest.mark.parametrize("name", ["lint", "bench"])
def test_format_json_is_how_every_report_says_json(name):
    fmt = _options(name)["--format"]
    assert "json" in fmt.type.choices and _options(name)["-f"] is fmt


def test_no_option_means_two_things():
    """An option name has one meaning in every command: the same kind of value."""
    kinds: dict[str, set] = {}
    for name in cli.list_commands(None):
        for p in _command(name).params:
            if isinstance(p, click.Option):
                for opt in p.opts:
                    kinds.setdefault(opt, set()).add(type(p.type).__name__ if not isinstance(p.type, click.Choice)
                                                     else "choice")
    assert kinds["--output"] == {"Path"} and kinds["-o"] == {"Path"}
    assert kinds["--size"] == {"Size"}


def test_help_shows_only_the_new_names():
    for name, old in (("bake", "--out,"), ("preview", "--out,"), ("bench", "--json")):
        text = matc(name, "--help", text=True).stdout
        assert "--label" in text and old not in text, text
    assert "--pixel-type" in matc("bake", "--help", text=True).stdout
    assert "--glsl-label" in matc("compile", "--help", text=True).stdout


# --------------------------------------------------------------------------- renamed options

def test_rewrite_renamed_is_exact_and_stops_at_double_dash():
    rules = (Renamed("--output", "--label", only_with=("-o", "--out")), Renamed("--out", "--output"))
    assert rewrite_renamed(["f", "-o", "x.exr", "--output", "d"], rules)[0] == ["f", "-o", "x.exr", "--label", "d"]
    assert rewrite_renamed(["f", "-ox.exr", "--output=d"], rules)[0] == ["f", "-ox.exr", "--label=d"]
    assert rewrite_renamed(["f", "--out", "x.exr", "--output", "d"], rules)[0] == \
        ["f", "--output", "x.exr", "--label", "d"]
    # Alone, --output is the file now; nothing after -- is an option.
    assert rewrite_renamed(["f", "--output", "x.exr"], rules) == (["f", "--output", "x.exr"], [])
    assert rewrite_renamed(["-o", "x", "--", "--output"], rules)[0] == ["-o", "x", "--", "--output"]
    assert rewrite_renamed(["--outputs", "x", "-o", "y"], rules)[0] == ["--outputs", "x", "-o", "y"]


@pytest.mark.parametrize("new, old", [
    (["--label", "displacement", "-o", "{out}"], ["--output", "displacement", "-o", "{out}"]),
    (["--label", "displacement", "--output", "{out}"], ["--output", "displacement", "--out", "{out}"]),
    (["--pixel-type", "float", "-o", "{out}"], ["--format", "float", "-o", "{out}"]),
])
@pytest.mark.slow
def test_bake_takes_the_old_names_with_a_warning(tmp_path, new, old):
    src = tmp_path / "red.mat"
    src.write_text(RED)
    outs = []
    for i, args in enumerate((new, old)):
        out = tmp_path / f"o{i}.exr"
        r = matc("bake", src, "--size", "3x2", "-q", *[a.format(out=out) for a in args])
        assert r.returncode == 0, r.stderr
        assert (b"deprecated" in r.stderr) == (args is old), r.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_the_warning_names_the_new_option(tmp_path):
    src = tmp_path / "red.mat"
    src.write_text(RED)
    r = matc("bake", src, "--size", "2", "-q", "-o", tmp_path / "a.exr", "--output", "displacement")
    assert r.returncode == 0
    assert r.stderr.decode().splitlines() == [
        "matc bake: warning: --output is deprecated; use --label (-o/--output is the file to write)"]


@pytest.mark.slow
def test_preview_takes_output_as_the_file_and_wxh(tmp_path):
    import OpenImageIO as oiio
    src = tmp_path / "red.mat"
    src.write_text(RED)
    out = tmp_path / "p.png"
    r = matc("preview", src, "--output", out, "--size", "30x20", "--samples", "1")
    assert r.returncode == 0 and r.stderr == b"", r.stderr
    spec = oiio.ImageInput.open(str(out)).spec()
    assert (spec.width, spec.height) == (30, 20)
    r = matc("preview", src, "-o", out, "--size", "4x0")
    assert r.returncode == 2 and b"--size" in r.stderr


def test_a_wide_preview_is_the_square_one_with_more_backdrop():
    """The sphere fills the shorter side, centred: the middle columns of a
    wide preview are the square preview."""
    import numpy as np
    from matc.frontend.loader import load_source
    from matc.run.preview import PreviewSettings, render
    material = load_source(MARBLE.read_text(), str(MARBLE)).materials[0]
    square = render(material, PreviewSettings(size=16, samples=1))
    wide = render(material, PreviewSettings(size=32, height=16, samples=1))
    assert wide.shape == (16, 32, 3) and square.shape == (16, 16, 3)
    assert np.array_equal(wide[:, 8:24], square)
    assert np.array_equal(render(material, PreviewSettings(size=16, height=16, samples=1)), square)


@pytest.mark.slow
def test_bench_format_json_and_the_old_json_flag(tmp_path):
    src = tmp_path / "red.mat"
    src.write_text(RED)
    args = ["--sizes", "4x2", "--samples", "1", "--precision", "float32", "--memory", "off"]
    new = matc("bench", src, "--format", "json", "--label", "displacement", *args)
    old = matc("bench", src, "--json", "--output", "displacement", *args)
    assert new.returncode == old.returncode == 0, new.stderr + old.stderr
    assert new.stderr == b""
    assert old.stderr.decode().splitlines() == ["matc bench: warning: --json is deprecated; use --format json",
                                                "matc bench: warning: --output is deprecated; use --label"]
    doc, doc_old = json.loads(new.stdout), json.loads(old.stdout)
    assert doc["output"] == doc_old["output"] == "displacement"
    assert {(row["width"], row["height"]) for row in doc["rows"]} == {(4, 2)}
    table = matc("bench", src, *args)
    assert table.returncode == 0 and not table.stdout.startswith(b"{")


def test_compile_glsl_label_and_its_old_name(tmp_path):
    src = tmp_path / "red.mat"
    src.write_text(RED)
    new = matc("compile", "-t", "glsl", "--glsl-form", "fragment", "--glsl-label", "displacement", src)
    old = matc("compile", "-t", "glsl", "--glsl-form", "fragment", "--glsl-output", "displacement", src)
    assert new.returncode == old.returncode == 0
    assert new.stdout == old.stdout and b"deprecated" in old.stderr and new.stderr == b""


# --------------------------------------------------------------------------- path spelling

SPELLINGS = ["m.mat", "./m.mat", "sub/../m.mat", "{abs}/m.mat", "{abs}/sub/../m.mat"]


@pytest.mark.parametrize("args", [
    ["compile"], ["compile", "-t", "json"], ["compile", "-t", "glsl"],
    ["compile", "-t", "glsl", "--glsl-form", "fragment"], ["compile", "-t", "glsl", "--glsl-form", "compute"],
    ["import"],
], ids=lambda a: " ".join(a[1:]) or a[0])
@pytest.mark.slow
def test_output_bytes_do_not_depend_on_how_the_path_was_spelled(tmp_path, args):
    (tmp_path / "sub").mkdir()
    (tmp_path / "m.mat").write_bytes(MARBLE.read_bytes())
    if args == ["import"]:
        (tmp_path / "m.json").write_bytes(matc("compile", "-t", "json", "m.mat", cwd=tmp_path).stdout)
    outs = set()
    for spelling in SPELLINGS:
        path = spelling.format(abs=tmp_path)
        if args == ["import"]:
            path = path.replace("m.mat", "m.json")
        r = matc(*args, path, "-o", tmp_path / "out", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.add((tmp_path / "out").read_bytes())
    assert len(outs) == 1


@pytest.mark.slow
def test_glsl_interface_does_not_depend_on_the_path(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "m.mat").write_bytes(MARBLE.read_bytes())
    outs = set()
    for spelling in SPELLINGS:
        r = matc("compile", "-t", "glsl", spelling.format(abs=tmp_path), "--interface-out", tmp_path / "i.json",
                 cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.add((tmp_path / "i.json").read_bytes())
    assert len(outs) == 1
