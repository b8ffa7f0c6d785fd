"""Syntax-error recovery costs the same at any depth (fuzz seed 200, mat
#1488: control characters 64,000 brackets deep made `matc import` run for
minutes, because lark's accepts() copies the whole parser stack for each
terminal it tries).  matc/frontend/parser.py asks the LALR table instead."""
from __future__ import annotations

import pytest

import robust_support as rs
from matc.frontend import parser as P

SNIPPETS = [
    "material m { output color(front: rgb(1, 1 1)) }\n",
    "material m { a = 1 + * 2\n output color(front: a) }\n",
    "material m { output color(front: ((((1)))))) }\n",
    "fn f(x) = x *\nmaterial m { output color(front: f(2)) }\n",
    "material m { output ramp(v, [0: #fff, 1 #000]) }\n",
    "import \"a.mat\" as\nmaterial m {",
    "material m { output color(front: [1, 2,, 3]) }\n",
    "material { } material m { output light(] }\n",
    "material m { output color(front: noise(v,, type: perlin)) }\n",
    ")))) material m { output color(front: 1) }",
]


@pytest.mark.parametrize("text", SNIPPETS)
def test_accepts_agrees_with_lark_at_every_error(text):
    """The table-driven answer is lark's own, at every error of these inputs."""
    seen = []

    def check(e):
        ip = getattr(e, "interactive_parser", None)
        if ip is None:
            return True
        assert P._accepts(ip) == ip.accepts()
        seen.append(e)
        return e.token.type != "$END"

    P._NESTING.start()
    try:
        P._parser().parse(text, on_error=check)
    except Exception:   # an input that cannot be finished ends the parse; the checks ran before
        pass
    finally:
        P._NESTING.active = False
    assert seen


@pytest.mark.parametrize("depth", [64_000, 90_000])
def test_errors_deep_inside_brackets_are_reported_without_hanging(tmp_path, depth):
    half = depth // 2
    text = ("material m {\n  output color(front: rgb(1, 1, 1) * " + "(" * half + "\x1b]0;x\x07"
            + "(" * half + "1" + ")" * depth + "\n}\n")
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_forked(["import", "in.mat", "-o", "out.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1, r.text
    assert "E101" in r.text and "E100" in r.text and "internal error" not in r.text
    assert not rs.problems(r, len(text))


def test_unclosed_brackets_at_end_of_file_close_in_one_pass(tmp_path):
    text = "material m {\n  output color(front: " + "(" * 60_000 + "1\n"
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_forked(["lint", "in.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1 and "E100" in r.text and "unexpected end of file" in r.text, r.text


def test_bench_escapes_a_material_name_from_json(tmp_path):
    """fuzz seed 300, json #4658: a JSON material named with an OSC title
    sequence reached bench's table header raw."""
    import json
    from matc import api
    red = api.compile(api.Source("material m { output color(front: rgb(1, 0, 0)) }\n", "m.mat"), target="json")
    doc = json.loads(red.output)
    doc["materials"][0]["name"] = "\x1b]0;pwned\x07\u202e"
    (tmp_path / "m.json").write_text(json.dumps(doc))
    r = rs.run_forked(["bench", "m.json", "--sizes", "2", "--samples", "1", "--memory", "off",
                       "--precision", "float32"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b"\x1b" not in r.out and "\u202e".encode() not in r.out
    assert b"\\x1b]0;pwned\\x07" in r.out


def test_emit_ir_escapes_a_material_name_from_json(tmp_path):
    """fuzz seed 400, json #15171: `--emit ir` printed a JSON material's name raw."""
    import json
    from matc import api
    red = api.compile(api.Source("material m { output color(front: rgb(1, 0, 0)) }\n", "m.mat"), target="json")
    doc = json.loads(red.output)
    doc["materials"][0]["name"] = "\x1b]0;pwned\x07"
    (tmp_path / "m.json").write_text(json.dumps(doc))
    r = rs.run_forked(["compile", "m.json", "--target", "json", "--emit", "ir"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b"\x1b" not in r.out and b"material \\x1b]0;pwned\\x07" in r.out


def test_a_scene_bitmap_path_with_a_nul_is_e703(tmp_path):
    """fuzz seed 400, scene #1388: a bitmap path holding NUL reached os.stat."""
    import json
    (tmp_path / "m.mat").write_text('material m {\n    output color(front: texture(7, geometry("map_u", "map_v", "")))\n}\n')
    (tmp_path / "scene.json").write_text(json.dumps({"version": 1, "bitmaps": {"7": "a\u0000b\u001b[2J.png"}}))
    r = rs.run_forked(["preview", "m.mat", "-o", "p.png", "--size", "4", "--scene", "scene.json"], cwd=tmp_path,
                      timeout=120)
    assert r.status in (1, 2) and "E703" in r.text and "NUL" in r.text, r.text
    assert "internal error" not in r.text and "\x1b" not in r.text
    assert not (tmp_path / "p.png").exists()


def test_emit_ir_prints_a_pass_that_changed_nothing_in_one_line(tmp_path):
    """fuzz seed 500, mat #5978: 1,650 minus signs printed the whole graph five
    times (580 KB for 1.7 KB); a pass that leaves the graph as it was says so."""
    text = "material m {\n  output color(front: rgb(1, 1, 1) * " + "-" * 1650 + "1)\n}\n"
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_forked(["compile", "in.mat", "--target", "bytes", "--emit", "ir"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b";; m after prune\n(unchanged)\n" in r.out
    assert not rs.problems(r, len(text))


def test_a_signal_right_after_the_temporary_file_is_made_leaves_nothing(tmp_path, monkeypatch):
    """CI under load: SIGINT landed after _make_temp created the file and before
    it returned the name, so atomic_path did not know what to remove."""
    from matc.system import atomic
    real = atomic._make_temp

    def made_then_interrupted(directory, prefix, suffix):
        real(directory, prefix, suffix)
        raise atomic.Interrupted(2)

    monkeypatch.setattr(atomic, "_make_temp", made_then_interrupted)
    with pytest.raises(atomic.Interrupted):
        atomic.write_atomic(str(tmp_path / "out.json"), b"{}")
    assert list(tmp_path.iterdir()) == []


def test_a_vml_bitmap_of_no_texels_is_e700_not_an_internal_error(tmp_path):
    """fuzz seed 600, vml #1054: <dimensions>0 0 0</dimensions> reached the texture look-up."""
    (tmp_path / "in.vml").write_text(
        '<?xml version="1.0"?>\n<vml version="1.0">\n<node-bitmap id="n4" name="empty">\n'
        '<dimensions>0 0 0</dimensions>\n<layers><layer-uint8 name="col_r"></layer-uint8></layers>\n'
        '</node-bitmap>\n<node-material id="n1" name="m"><fragments>\n'
        '<fragment-geometry id="f2"><layer_r>map_u</layer_r><layer_g>map_v</layer_g><layer_b></layer_b>'
        '</fragment-geometry>\n'
        '<fragment-texture id="f1"><bitmap>n4</bitmap><layer_r>col_r</layer_r><layer_g></layer_g><layer_b></layer_b>'
        '<mapping>f2</mapping></fragment-texture>\n'
        '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
        '</fragments></node-material>\n</vml>\n')
    r = rs.run_forked(["bake", "in.vml", "-o", "o.png", "--size", "2", "--samples", "4", "-q"], cwd=tmp_path,
                      timeout=120)
    assert r.status == 1 and "E700" in r.text and "internal error" not in r.text, r.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vml"]


def test_fmt_diff_of_a_huge_change_is_one_hunk_that_patch_applies(tmp_path):
    """fuzz seed 600, mat #14738: 20,000 one-line functions took difflib 61 s."""
    import shutil
    import subprocess
    text = "".join(f"fn f{i}() = {i}\n" for i in range(20_000))
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_forked(["fmt", "--diff", "in.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1, r.text
    assert b"@@ -1,20000 +1,39999 @@" in r.out
    if shutil.which("patch"):
        (tmp_path / "d.diff").write_bytes(r.out)
        subprocess.run(["patch", "-s", "in.mat", "d.diff"], cwd=tmp_path, check=True, timeout=60)
        assert rs.run_forked(["fmt", "--check", "in.mat"], cwd=tmp_path, timeout=120).status == 0
