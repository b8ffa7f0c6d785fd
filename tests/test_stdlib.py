"""The bundled materials: each compiles to bytes and JSON and lints clean, the
set uses every fragment type and enum value between them, and ``import``
finds the stdlib from anywhere."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from cli_support import matc

from matc.ir import fragments as ir
from matc.compiler import compile_paths, emit, lint_paths
from matc.frontend.loader import stdlib_dirs

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
FILES = sorted(STDLIB.glob("*.mat"))
MATERIAL_FILES = [p for p in FILES if p.name != "common.mat"]


def _ids(paths):
    return [p.name for p in paths]


def _compiled(path: Path, optimise: bool = True) -> ir.Program:
    res = compile_paths([str(path)], optimise=optimise)
    assert res.program is not None, [f"{d.code} {d.message}" for d in res.diagnostics]
    return res.program


@pytest.fixture(scope="module")
def programs() -> dict[str, ir.Program]:
    return {p.name: _compiled(p) for p in MATERIAL_FILES}


def test_at_least_eight_materials_and_common():
    assert len(MATERIAL_FILES) >= 8
    assert (STDLIB / "common.mat").is_file()
    assert (STDLIB / "plain_gray.mat").is_file()


@pytest.mark.parametrize("path", MATERIAL_FILES, ids=_ids(MATERIAL_FILES))
def test_compiles_to_bytes_and_json(path, programs):
    program = programs[path.name]
    assert program.materials, "a stdlib file should define a material"
    data = emit(program, "bytes", node_id=9)
    assert data[:1] == bytes([68])                 # m_fragment_create
    assert data[1:5] == (9).to_bytes(4, "big")     # for the node asked for
    assert emit(program, "bytes", node_id=9) == data
    doc = json.loads(emit(program, "json").decode("utf-8"))
    assert isinstance(doc, dict)
    # The JSON names every material we compiled.
    text = json.dumps(doc)
    for m in program.materials:
        assert m.name in text


@pytest.mark.parametrize("path", MATERIAL_FILES, ids=_ids(MATERIAL_FILES))
def test_bytes_decode_back_to_the_same_graph(path, programs):
    from matc.readers.wire import decode_stream

    program = programs[path.name]
    res = decode_stream(emit(program, "bytes"), source=path.name)
    assert not [d for d in res.diagnostics if d.level >= 2], res.diagnostics
    got = list(res.materials)
    assert len(got) == len(program.materials)
    for before, after in zip(program.materials, got):
        assert len(after.fragments) == len(before.fragments)
        assert _shape(after) == _shape(before)


def _shape(m: ir.Material) -> list:
    """The graph up to renumbering: each output as a tree of fragment keys, links
    replaced by the shape of what they link to (the stdlib graphs are small DAGs)."""
    memo: dict = {}

    def key(fid):
        if fid is None:
            return None
        if fid not in memo:
            f = m.fragments[fid]
            unlinked = ir.relink(f, {r: None for r in ir.links(f)})
            memo[fid] = (ir.fragment_key(unlinked), tuple(key(getattr(f, n)) for n in ir.link_fields(f)))
        return memo[fid]

    return sorted(repr(key(fid)) for fid, _ in m.outputs())


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_lints_clean(path):
    diags = lint_paths([str(path)])
    assert diags == [], [f"{d.span}: {d.code} {d.message}" for d in diags]


def test_lint_command_fails_on_nothing_even_at_warning_level():
    r = matc("lint", "--fail-on", "warning", *FILES, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout == ""


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_starts_with_a_comment_naming_its_fragments(path):
    text = path.read_text(encoding="utf-8")
    assert text.startswith(f"# {path.name}:"), "the first line says what the file is"
    if path.name != "common.mat":
        header = _header(text)
        assert "Fragments:" in header
        assert "Scene inputs:" in header


def _header(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(lines)


@pytest.mark.parametrize("path", MATERIAL_FILES, ids=_ids(MATERIAL_FILES))
def test_header_lists_the_fragment_types_and_scene_inputs_it_uses(path, programs):
    """The comment is documentation: it must not drift from what the file makes."""
    header = _header(path.read_text(encoding="utf-8"))
    words = set(re.findall(r"[a-z_]+", header.lower()))
    for m in programs[path.name].materials:
        for f in m.fragments.values():
            name = f.TYPE.name.lower()
            assert name in words, f"{path.name} makes a {name} fragment its header does not mention"
            if isinstance(f, ir.Geometry):
                for layer in (f.layer_r, f.layer_g, f.layer_b):
                    assert not layer or layer in header, f"geometry layer {layer!r} not named as a scene input"
            if isinstance(f, ir.Texture):
                assert re.search(rf"\bid\s+{f.bitmap}\b", header), f"bitmap node {f.bitmap} not named"
            if isinstance(f, ir.Animation):
                assert f'"{f.label}"' in header


def test_plain_gray_is_the_spec_example(programs):
    (m,) = programs["plain_gray.mat"].materials
    frags = dict(m.fragments)
    assert len(frags) == 2
    (out_id, out), = m.outputs()
    assert out.label == "color" and out.back is None
    color = frags[out.front]
    assert isinstance(color, ir.Color) and color.rgb == (0.5, 0.5, 0.5)
    # Two commands: the color, then the output linking it (front only, 0xFFFF back).
    data = emit(programs["plain_gray.mat"], "bytes", node_id=5)
    gray = bytes.fromhex("44 00000005 0001 00" + "000000003fe00000" * 3)
    assert data == gray + bytes.fromhex("44 00000005 0002 0f 636f6c6f7200 0001 ffff")


def _all_fragments(programs):
    for prog in programs.values():
        for m in prog.materials:
            yield from m.fragments.values()


def test_set_uses_every_fragment_type(programs):
    seen = {f.TYPE for f in _all_fragments(programs)}
    assert seen == set(ir.FragmentType), sorted(t.name for t in set(ir.FragmentType) - seen)


@pytest.mark.parametrize("cls, field, enum", [
    (ir.Light, "type", ir.LightType),
    (ir.Noise, "type", ir.NoiseType),
    (ir.Blender, "type", ir.BlendType),
    (ir.Ramp, "type", ir.RampType),
    (ir.Ramp, "channel", ir.RampChannel),
])
def test_set_uses_every_enum_value(programs, cls, field, enum):
    seen = {getattr(f, field) for f in _all_fragments(programs) if isinstance(f, cls)}
    assert seen == set(enum), sorted(e.name for e in set(enum) - seen)


def test_set_uses_both_clamps_and_every_output_shape(programs):
    frags = list(_all_fragments(programs))
    assert {f.min for f in frags if isinstance(f, ir.Clamp)} == {True, False}
    shapes = {(f.label, f.front is not None, f.back is not None) for f in frags if isinstance(f, ir.Output)}
    assert ("color", True, False) in shapes
    assert ("color", True, True) in shapes
    assert any(label == "displacement" for label, _, _ in shapes)


def test_optimiser_keeps_what_the_unoptimised_graph_shows(programs):
    """Coverage is measured on optimised graphs; -O0 must have at least as much."""
    for p in MATERIAL_FILES:
        raw = _compiled(p, optimise=False)
        for a, b in zip(raw.materials, programs[p.name].materials):
            assert {f.TYPE for f in b.fragments.values()} <= {f.TYPE for f in a.fragments.values()}
            assert len(b.fragments) <= len(a.fragments)


# --------------------------------------------------------------------------- imports

def test_stdlib_dir_is_on_the_search_path():
    assert STDLIB.resolve() in [d.resolve() for d in stdlib_dirs()]


def _material_using_common(tmp_path: Path) -> Path:
    src = tmp_path / "elsewhere" / "mine.mat"
    src.parent.mkdir()
    src.write_text('import "common.mat"\n\n'
                   'material mine {\n'
                   '    output color(front: saturate(tint(uv_scaled(2), #ff8000)))\n'
                   '}\n', encoding="utf-8")
    return src


def test_import_common_from_another_directory(tmp_path):
    src = _material_using_common(tmp_path)
    assert not (src.parent / "common.mat").exists()
    assert lint_paths([str(src)]) == []
    (m,) = _compiled(src).materials
    geo = [f for f in m.fragments.values() if isinstance(f, ir.Geometry)]
    assert [(g.layer_r, g.layer_g, g.layer_b) for g in geo] == [("map_u", "map_v", "")]
    clamps = sorted((f.min, f.limit) for f in m.fragments.values() if isinstance(f, ir.Clamp))
    assert clamps == [(False, (0.0, 0.0, 0.0)), (True, (1.0, 1.0, 1.0))]


def test_import_through_the_cli_from_another_directory(tmp_path):
    src = _material_using_common(tmp_path)
    r = matc("compile", "-t", "json", src.name, cwd=src.parent, text=True)
    assert r.returncode == 0, r.stderr
    assert "map_u" in r.stdout


def test_matc_path_is_searched_before_the_bundled_stdlib(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    lib.mkdir()
    # A common.mat of our own shadows the bundled one.
    (lib / "common.mat").write_text("fn uv() = geometry(\"map_v\", \"map_u\", \"\")\n", encoding="utf-8")
    src = tmp_path / "src" / "m.mat"
    src.parent.mkdir()
    src.write_text('import "common.mat"\nmaterial m { output color(front: uv()) }\n', encoding="utf-8")
    monkeypatch.setenv("MATC_PATH", str(lib))
    (m,) = _compiled(src).materials
    (geo,) = [f for f in m.fragments.values() if isinstance(f, ir.Geometry)]
    assert geo.layer_r == "map_v"
    monkeypatch.delenv("MATC_PATH")
    (m,) = _compiled(src).materials
    (geo,) = [f for f in m.fragments.values() if isinstance(f, ir.Geometry)]
    assert geo.layer_r == "map_u"


def test_missing_import_says_where_it_looked(tmp_path):
    src = tmp_path / "m.mat"
    src.write_text('import "no_such_file.mat"\nmaterial m { output color(front: 1) }\n', encoding="utf-8")
    diags = lint_paths([str(src)])
    (d,) = [d for d in diags if d.code == "E103"]
    assert "no_such_file.mat" in d.message and str(STDLIB.name) in d.message
    assert d.span is not None and d.span.line == 1


@pytest.mark.parametrize("path", [p for p in MATERIAL_FILES if 'import "common.mat"' in p.read_text()],
                         ids=lambda p: p.name)
def test_stdlib_materials_compile_when_copied_elsewhere(path, tmp_path):
    """A user's copy of a stdlib material still finds common.mat in the stdlib."""
    copy = tmp_path / path.name
    copy.write_text(path.read_text(encoding="utf-8"), encoding="utf-8")
    assert emit(_compiled(copy), "bytes") == emit(_compiled(path), "bytes")


# --------------------------------------------------------------------------- package data

def _package_data() -> list[str]:
    """Every file under matc/data, relative to matc/."""
    pkg = ROOT / "matc"
    return sorted(p.relative_to(pkg).as_posix() for p in (pkg / "data").rglob("*")
                  if p.is_file() and "__pycache__" not in p.parts)


def test_the_package_data_is_real_files_and_every_one_is_shipped():
    # A symbolic link in package data breaks in an sdist and on Windows: the
    # grammar and the stdlib live in matc/data/ themselves, their one copy.
    import fnmatch
    tomllib = pytest.importorskip("tomllib")
    links = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "matc").rglob("*") if p.is_symlink())
    assert links == []
    data = _package_data()
    assert {"data/grammar/matc.lark", "data/stdlib_materials/marble.mat", "data/stdlib_materials/bitmaps/7.png"} \
        <= set(data)
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["tool"]["setuptools"]["package-data"]["matc"]
    assert [d for d in data if not any(fnmatch.fnmatchcase(d, g) for g in globs)] == []
    assert stdlib_dirs()[-1] == STDLIB


@pytest.mark.slow
def test_an_sdist_holds_the_grammar_and_the_stdlib(tmp_path):
    """Built from a copy of the tree (building writes an egg-info beside pyproject.toml)."""
    import shutil
    import subprocess
    import sys
    import tarfile
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "matc", src / "matc", ignore=shutil.ignore_patterns("__pycache__"))
    r = subprocess.run([sys.executable, "-c", "import sys; from setuptools import build_meta; "
                        "print(build_meta.build_sdist(sys.argv[1]))", str(tmp_path)],
                       cwd=src, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    with tarfile.open(tmp_path / r.stdout.split()[-1]) as sdist:
        members = sdist.getmembers()
    assert [m.name for m in members if m.issym() or m.islnk()] == []
    shipped = {m.name.split("/", 1)[1] for m in members if m.isfile()}
    assert {f"matc/{d}" for d in _package_data()} <= shipped
