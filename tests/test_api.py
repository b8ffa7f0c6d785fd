"""The library API (matc.api), the commands over it, and the one exit rule."""
from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import matc
from cli_support import matc as run_matc
from matc.diagnostics import CODES, INPUT, READ, TROUBLE, Severity, diag, exit_status
from matc.ir.fragments import Span

ROOT = Path(__file__).resolve().parent.parent
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
COMMANDS = ROOT / "matc" / "commands"
RED = "material red { output color(front: rgb(1, 0, 0)) }\n"
TWO = RED + "material blue { output color(front: rgb(0, 0, 1)) }\n"
READS_A = 'material m { output color(front: geometry("a", "a", "a")) }\n'


def cli(*args, cwd=None, stdin=None):
    return run_matc(*args, cwd=cwd, input=stdin)


# --------------------------------------------------------------------------- the README


@pytest.mark.slow
def test_the_readme_example_runs():
    text = (ROOT / "README.md").read_text("utf-8")
    block = re.search(r"## The library API.*?```python\n(.*?)```", text, re.S)
    assert block, "README.md has no python example under 'The library API'"
    r = subprocess.run([sys.executable, "-c", block.group(1)], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "m.mat:1:34: error:" in r.stdout and "[E104]" in r.stdout


# --------------------------------------------------------------------------- cheap to import


@pytest.mark.slow
def test_import_matc_and_the_api_load_neither_numpy_nor_openimageio():
    code = ("import sys, matc\n"
            "for name in ('compile', 'lint', 'fmt', 'import_', 'bake_texture', 'render_preview', 'bench',\n"
            "             'Source', 'ContextOptions', 'exit_status'):\n"
            "    getattr(matc, name)\n"
            "r = matc.lint(matc.Source('material m { output color(front: 1) }\\n', 'm.mat'))\n"
            "assert r.ok\n"
            "heavy = [m for m in ('numpy', 'OpenImageIO') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr


def test_unknown_names_are_attribute_errors():
    with pytest.raises(AttributeError):
        matc.no_such_function
    assert "compile" in dir(matc)


def test_everything_the_runs_take_and_give_is_exported():
    import dataclasses
    from matc import api
    for name in api.__all__:
        assert getattr(api, name) is getattr(matc, name)
    wanted = {"BakeSettings", "MapOptions", "PreviewSettings", "TimeRange", "DisplayTransform", "BakeResult",
              "TextureSet", "WrittenMap", "SamplingChoice", "Bench", "BenchRow", "Recommendation", "ContextOptions"}
    assert wanted <= set(api.__all__)
    # the library's words, not the command line's: a label and a pixel type, not an "output" and a "format"
    fields = {f.name for f in dataclasses.fields(matc.BakeSettings)}
    assert {"label", "pixel_type"} <= fields and not fields & {"output", "format"}
    assert "label" in {f.name for f in dataclasses.fields(matc.PreviewSettings)}


def test_a_set_takes_its_packages_by_kind(tmp_path):
    src = 'material m { output color(front: rgb(1, 0, 0))\n output displacement(front: geometry("map_u", "", "")) }\n'
    res = matc.bake_set(matc.Source(src, "m.mat"), str(tmp_path / "m_{map}.png"), maps=["albedo"],
                        settings=matc.BakeSettings(width=4, height=4, samples=1),
                        packages={"gltf": str(tmp_path / "m.gltf")})
    assert res.ok, res.diagnostics
    assert (tmp_path / "m.gltf").is_file() and (tmp_path / "m_normal.png").is_file()
    # what it gives is the API's own types, each file a BakeResult as a single bake's is
    (ts,) = res.sets
    assert isinstance(ts, matc.TextureSet) and all(isinstance(m, matc.WrittenMap) for m in ts.maps)
    got = res.results["m"]
    assert set(got) == {m.map for m in ts.maps} and all(isinstance(r, matc.BakeResult) for r in got.values())
    assert got["albedo"].path == str(tmp_path / "m_albedo.png") and got["albedo"].constant == (1.0, 0.0, 0.0)
    bad = matc.bake_set(matc.Source(src, "m.mat"), str(tmp_path / "m_{map}.png"), packages={"usd": "m.usd"})
    assert [d.code for d in bad.diagnostics] == ["E901"] and "usd" in bad.diagnostics[0].message
    # the command line's spelling, pairs of its options, is not the library's: refused, nothing written
    words = matc.bake_set(matc.Source(src, "m.mat"), str(tmp_path / "w_{map}.png"),
                          packages=[("--gltf", str(tmp_path / "w.gltf"))])
    assert [d.code for d in words.diagnostics] == ["E901"] and '{"gltf": path' in words.diagnostics[0].message
    assert not list(tmp_path.glob("w*"))
    # what a package refuses names it as its caller does: the API's argument, or a Package's own name
    for packages, said in (({"gltf": str(tmp_path / "w.json")}, 'packages["gltf"] '),
                           ([matc.Package("gltf", str(tmp_path / "w.json"), "--gltf")], "--gltf ")):
        got = matc.bake_set(matc.Source(src, "m.mat"), str(tmp_path / "w_{map}.png"), packages=packages)
        assert [d.code for d in got.diagnostics] == ["E901"], got.diagnostics
        assert got.diagnostics[0].message.startswith(said + str(tmp_path / "w.json")), got.diagnostics
    assert not list(tmp_path.glob("w*"))


# --------------------------------------------------------------------------- exit classes and the rule


def test_every_code_has_an_exit_class():
    assert {c.exit_class for c in CODES.values()} <= {INPUT, TROUBLE, READ}
    assert {c for c, v in CODES.items() if v.exit_class == TROUBLE} == {"E702", "E703", "E900", "E901", "E902", "E930", "E940", "E941", "E943", "E945"}
    assert [c for c, v in CODES.items() if v.exit_class == READ] == ["E112"]


def test_e112_is_trouble_without_a_place_and_the_inputs_fault_with_one():
    assert diag("E112", "cannot read x").exit_class == TROUBLE
    assert diag("E112", "x is not UTF-8", Span("x", 1, 1, 1, 2)).exit_class == INPUT


@pytest.mark.parametrize("codes, rule, status", [
    ((), {}, 0),
    (("W400",), {}, 0),
    (("W400",), {"fail_on": Severity.WARNING}, 1),
    (("E104",), {}, 1),
    (("E104",), {"fail_on": None}, 0),
    (("E104", "E901"), {}, 2),             # trouble wins over the input's errors
    (("E703",), {"fail_on": None}, 2),     # and over --fail-on never
    ((), {"findings": True}, 1),           # fmt --check: a file would change
], ids=lambda v: repr(v))
def test_the_exit_rule(codes, rule, status):
    assert exit_status([diag(c, "m") for c in codes], **rule) == status


def test_the_language_page_gives_each_trouble_code_its_class():
    page = (ROOT / "man" / "matc-language.7").read_text("utf-8")
    for code, c in CODES.items():
        entry = page.split(f".B {code} {c.name}\n", 1)[1].split("\n.TP", 1)[0].split("\n.S", 1)[0]
        assert ("Exit class: trouble" in entry) == (c.exit_class != INPUT), code


# --------------------------------------------------------------------------- commands are click only


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text("utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out += [f"{'.' * node.level}{node.module or ''}:{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names]
    return out


@pytest.mark.parametrize("path", sorted(COMMANDS.glob("*_cmd.py")), ids=lambda p: p.stem)
def test_commands_import_nothing_from_each_other(path):
    others = [i for i in _imports(path) if "_cmd" in i]
    assert not others, others


@pytest.mark.parametrize("path", sorted(COMMANDS.glob("*.py")), ids=lambda p: p.stem)
def test_commands_reach_a_run_through_the_run_layer_only(path):
    """A command calls matc.api and matc.run, never an engine or an image
    writer below them (function-local imports included)."""
    below = [i for i in _imports(path) if i.split(":")[0].startswith(("matc.engines", "matc.imageio"))]
    assert not below, below


@pytest.mark.parametrize("path", sorted(COMMANDS.glob("*.py")), ids=lambda p: p.stem)
def test_commands_write_no_exit_rule_of_their_own(path):
    """Every exit status comes from matc.diagnostics.exit_status: no literal
    status, and no diagnostic code a command would have to know the class of."""
    tree = ast.parse(path.read_text("utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "SystemExit":
            assert not any(isinstance(a, ast.Constant) for a in ast.walk(node)), ast.unparse(node)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and path.stem != "common":
            assert not re.fullmatch(r"[EWN]\d{3}", node.value), node.value


# --------------------------------------------------------------------------- compile and lint


def test_compile_text_gives_the_bytes_the_command_writes(tmp_path):
    (tmp_path / "red.mat").write_text(RED)
    for target in ("json", "bytes", "glsl"):
        res = matc.compile(matc.Source(RED, "red.mat"), target=target)
        assert res.ok and res.stage is None and res.exit_status() == 0
        r = cli("compile", "-t", target, "red.mat", "-o", f"red.{target}", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / f"red.{target}").read_bytes() == res.output, target


def test_compile_paths_and_bytes_inputs(tmp_path):
    data = matc.compile(matc.Source(RED, "red.mat")).output
    (tmp_path / "red.bin").write_bytes(data)
    back = matc.compile([tmp_path / "red.bin"], target="json")      # a PathLike in a list
    assert back.ok and len(back.program.materials) == 1
    assert matc.compile(matc.Source(data, "stream.bin"), target="json").output == back.output


def test_compile_errors_are_results_not_exceptions(tmp_path):
    bad = matc.compile(matc.Source("material m { output color(front: nowhere) }\n", "m.mat"))
    assert (bad.ok, bad.stage, bad.output, bad.exit_status()) == (False, "check", None, 1)
    assert [d.code for d in bad.diagnostics] == ["E104"]
    missing = matc.compile(tmp_path / "missing.mat")
    assert missing.exit_status() == 2 and [d.code for d in missing.diagnostics] == ["E112"]


def test_compile_emit_refusals_are_the_emit_stage():
    res = matc.compile(matc.Source(RED, "red.mat"), target="glsl", glsl_form="compute", glsl_output="nope")
    assert res.stage == "emit" and res.output is None and res.exit_status() == 2
    assert [d.code for d in res.diagnostics] == ["E901"]


def test_compile_glsl_interface_is_returned_not_written():
    res = matc.compile(matc.Source(RED, "red.mat"), target="glsl", interface=True)
    assert json.loads(res.interface)["functions"]


def test_emit_ir_text():
    res = matc.compile(matc.Source(RED, "red.mat"), emit_ir=True)
    assert res.output.startswith(b";; red after input\n")


def test_lint_findings_and_fail_on():
    res = matc.lint(matc.Source("material m {\n x = 1\n output color(front: 1)\n}\n", "m.mat"))
    assert [d.code for d in res.diagnostics] == ["W401"] and res.ok
    assert res.exit_status() == 0 and res.exit_status(fail_on=Severity.WARNING) == 1


# --------------------------------------------------------------------------- fmt and import


def test_fmt_text():
    res = matc.fmt(matc.Source("material  m{output color(front:1)}\n", "m.mat"))
    assert res.changed and res.text == "material m {\n    output color(front: 1)\n}\n"
    again = matc.fmt(matc.Source(res.text, "m.mat"))
    assert not again.changed and again.exit_status() == 0
    broken = matc.fmt(matc.Source("material m {", "m.mat"))
    assert broken.text is None and broken.exit_status() == 1
    assert matc.fmt(matc.Source(b"\xff", "m.mat")).exit_status() == 1       # bytes that are not UTF-8


def test_import_json_gives_source_that_compiles_back():
    graph = matc.compile(matc.Source(TWO, "two.mat"), target="json").output
    res = matc.import_(matc.Source(graph, "two.json"))
    assert res.ok and [m.name for m in res.materials] == ["red", "blue"]
    assert matc.compile(matc.Source(res.text, "back.mat"), target="json").output == graph


def test_import_of_nothing():
    # a clean input without a material: the request is at fault (2) ...
    empty = matc.import_(matc.Source(b"<vml/>", "e.vml"))
    assert empty.text is None and empty.diagnostics[-1].code == "E901" and empty.exit_status() == 2
    # ... one whose errors are why there is none: the input is (1), as the E901 says too
    bad = matc.import_(matc.Source(b'{"format": "matc-graph"', "b.json"))
    assert bad.diagnostics[-1].code == "E901" and bad.exit_status() == 1
    r = cli("import", "-", "--input-format", "json", stdin=b'{"format": "matc-graph"')
    assert r.returncode == 1 and b"no material to import" in r.stderr


# --------------------------------------------------------------------------- bake, preview, bench


def test_bake_to_pixels_and_to_a_file(tmp_path):
    from matc.engines.bands import BakeSettings
    settings = BakeSettings(width=3, height=2)
    mem = matc.bake_texture(matc.Source(RED, "red.mat"), settings=settings)
    assert mem.ok and mem.material == "red" and mem.pixels.shape == (2, 3, 3)
    assert mem.pixels[..., 0].min() == 1.0 and mem.pixels[..., 1:].max() == 0.0
    seen = []
    out = tmp_path / "red.exr"
    disk = matc.bake_texture(matc.Source(RED, "red.mat"), str(out), settings=settings,
                             progress=lambda *a: seen.append(a))
    assert disk.ok and disk.result.constant == (1.0, 0.0, 0.0) and out.exists()
    assert seen and seen[-1] == ("red", 2, 2)


def test_bake_problems_carry_their_exit_class(tmp_path):
    lacks = matc.bake_texture(matc.Source(READS_A, "a.mat"))
    assert [d.code for d in lacks.diagnostics] == ["E700"] and lacks.exit_status() == 1
    given = matc.bake_texture(matc.Source(READS_A, "a.mat"), context=matc.ContextOptions(layers=["a=u"]),
                              settings=__import__("matc.engines.bands").engines.bands.BakeSettings(width=2, height=2))
    assert given.ok
    two = matc.bake_texture(matc.Source(TWO, "two.mat"))
    assert two.exit_status() == 2 and "choose one with --material" in two.diagnostics[0].message
    src = tmp_path / "red.mat"
    src.write_text(RED)
    same = matc.bake_texture(str(src), str(src))        # the output is the input
    assert same.exit_status() == 2 and same.diagnostics[0].code == "E900" and src.read_text() == RED


def test_preview_pixels():
    res = matc.render_preview(matc.Source(RED, "red.mat"), settings=matc.PreviewSettings(size=8, samples=1))
    assert res.ok and res.pixels.shape == (8, 8, 3)


def test_bench_quick():
    res = matc.bench(matc.Source(RED, "red.mat"), sizes=[4], samples=[1], precisions=["float32"], memory="off")
    assert res.ok and res.bench.rows and res.material == "red"
    lacks = matc.bench(matc.Source(READS_A, "a.mat"), sizes=[4], samples=[1], memory="off")
    assert lacks.bench is None and lacks.exit_status() == 1
