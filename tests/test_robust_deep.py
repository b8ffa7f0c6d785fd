"""Deep nesting and large inputs, through every construct and every stage.

Each run is in-process and guarded (robust_support.run_guarded), bounded by a generous
CPU-time limit that only catches hangs; nothing here asserts a duration.  What is
asserted: a correct result or a diagnostic with a location, never an internal
error, a traceback or a crashed interpreter."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

import cli_support
import robust_support as rs
from matc.limits import MAX_NESTING

ROOT = Path(__file__).resolve().parent.parent
GEO = 'geometry("map_u", "map_v", "")'


def matc(*args, timeout=240):
    """``matc ARGS`` in this process from the repository, guarded
    (robust_support.run_guarded: past ``timeout`` CPU seconds it is a hang),
    read like a subprocess's result.  A C stack that overflows would end this
    pytest-xdist worker, which pytest-xdist reports as the test's failure and
    replaces; a real process per run cost about 0.4 s of CPU each, 200 runs."""
    run = rs.run_guarded(args, cwd=ROOT, timeout=timeout)
    assert run.escaped is None, f"{run.argv}: {run.escaped}"      # a hang, or an exception out of main
    return cli_support.Result(run.argv, run.status, run.out, run.err)


def text(r) -> str:
    return (r.stdout + r.stderr).decode("utf-8", "replace")


def assert_clean(r, ok=(0,)):
    """Exit status in ``ok`` (or 1 with a located diagnostic), no internal error, no crash."""
    out = text(r)
    assert r.returncode >= 0, f"killed by signal {-r.returncode}"
    assert "internal error" not in out and "Traceback" not in out and "RecursionError" not in out, out[-2000:]
    if r.returncode not in ok:
        assert r.returncode == 1, out[-2000:]
        assert re.search(r":\d+:\d+: error: .*\[E\d{3}\]", out), out[-2000:]


def _wrap(n, pre, post, core):
    return pre * n + core + post * n


def _material(expr, extra="", fns=""):
    return f"{fns}material m {{\n    g = {GEO}\n{extra}    output color(front: {expr})\n}}\n"


CONSTRUCTS = {
    "parens": lambda n: _material(_wrap(n, "(", ")", "g")),
    "unary-minus": lambda n: _material("- " * n + "g"),
    "minus-parens": lambda n: _material(_wrap(n // 2, "-(", ")", "g")),
    "builtin-call": lambda n: _material(_wrap(n, "min(", ", 2)", "g")),
    "mix": lambda n: _material(_wrap(n, "mix(g, ", ", 0.5)", "g")),
    "function-call": lambda n: _material(_wrap(n, "f(", ")", "g"), fns="fn f(x) = x * 0.5\n"),
    "function-body": lambda n: _material("f(g)", fns="fn f(x) = " + _wrap(n, "max(", ", 0)", "x") + "\n"),
    "function-chain": lambda n: _material(f"f{n}(g)", fns="fn f0(x) = x\n" + "".join(
        f"fn f{i}(x) = f{i - 1}(x) + 0.5\n" for i in range(1, n + 1))),
    "ramp-mapping": lambda n: _material(_wrap(n, "ramp(", ") { 0: 0  1: 1 }", "g")),
    "ramp-point": lambda n: _material("ramp(g) { " + _wrap(n, "(", ")", "0.25") + ": #ffffff  1: 0 }"),
    "matrix-entry": lambda n: _material("matrix(g, [" + ", ".join([_wrap(n, "(", ")", "1")] + ["0"] * 15) + "])"),
    "sum-chain": lambda n: _material(" + ".join(["g"] * n)),
    "sum-right": lambda n: _material(_wrap(n, "g + (", ")", "g")),
    "difference-right": lambda n: _material(_wrap(n, "g - (", ")", "g")),
    "product-right": lambda n: _material(_wrap(n, "g * (", ")", "g")),
    "quotient-right": lambda n: _material(_wrap(n, "g / (", ")", "g")),
    "binding-chain": lambda n: _material(f"x{n}", extra="    x0 = g\n" + "".join(
        f"    x{i} = x{i - 1} * x{i - 1}\n" for i in range(1, n + 1))),
}

# Deep enough that any walk still recursing in Python outside matc.system.deep's big
# stack (the default limit is 1000 frames) fails; small enough to stay quick.
DEPTH = 1500


def _commands(src: Path) -> dict:
    j = src.with_suffix(".json")
    return {
        "lint": [["lint", src]],
        "compile-bytes": [["compile", "-O0", src, "-o", src.with_suffix(".bin")]],
        "compile-json": [["compile", "-O0", src, "-t", "json", "-o", j]],
        "compile-glsl": [["compile", "-O0", src, "-t", "glsl", "-o", src.with_suffix(".glsl")]],
        "import": [["compile", "-O0", src, "-t", "json", "-o", j], ["import", j, "-o", src.with_suffix(".imp.mat")]],
        "fmt": [["fmt", src]],
        "bake": [["bake", src, "--size", "4x4", "-o", src.with_suffix(".exr")]],
    }


@pytest.mark.parametrize("command", list(_commands(Path("x.mat"))))
@pytest.mark.parametrize("construct", list(CONSTRUCTS))
@pytest.mark.slow
def test_deep_construct_through_every_command(tmp_path, construct, command):
    src = tmp_path / "deep.mat"
    src.write_text(CONSTRUCTS[construct](DEPTH), encoding="utf-8")
    for args in _commands(src)[command]:
        r = matc(*args)
        assert_clean(r)
        assert r.returncode == 0, text(r)[-2000:]
    if command == "fmt":       # formatted, it still means the same and is a fixed point
        assert matc("fmt", "--check", src).returncode == 0
        assert matc("lint", src).returncode == 0
    if command == "import":    # the imported source is readable and compiles
        imported = src.with_suffix(".imp.mat").read_text(encoding="utf-8")
        assert max(len(line) for line in imported.splitlines()) <= 200
        assert matc("compile", "-O0", src.with_suffix(".imp.mat"), "-o", tmp_path / "again.bin").returncode == 0


@pytest.mark.parametrize("construct", ["parens", "unary-minus", "builtin-call", "ramp-mapping", "matrix-entry"])
@pytest.mark.slow
def test_past_max_nesting_is_e109_at_the_token(tmp_path, construct):
    src = tmp_path / "deeper.mat"
    src.write_text(CONSTRUCTS[construct](MAX_NESTING + 5), encoding="utf-8")
    commands = [["lint", "-f", "json", src], ["fmt", "--check", src]]      # the loader's parse, and fmt's
    if construct == "parens":       # compile reads through the loader as lint does: once is enough
        commands.append(["compile", src, "-o", tmp_path / "o.bin"])
    runs = [matc(*args) for args in commands]
    for r in runs:
        assert r.returncode == 1, text(r)[-500:]
        assert "E109" in text(r) and "internal error" not in text(r)
    diags = json.loads(runs[0].stdout)["diagnostics"]       # the lint's report (each 100,000-deep run ~2 CPU s)
    assert [d["code"] for d in diags] == ["E109"]
    assert diags[0]["location"]["line"] == 3 and diags[0]["location"]["column"] > MAX_NESTING


@pytest.mark.slow
def test_parens_at_max_nesting_compile_and_format(tmp_path):
    src = tmp_path / "limit.mat"
    src.write_text(CONSTRUCTS["parens"](MAX_NESTING - 2), encoding="utf-8")
    r = matc("compile", src, "-o", tmp_path / "o.bin")
    assert_clean(r)
    assert r.returncode == 0
    r = matc("fmt", src)
    assert_clean(r)
    assert r.returncode == 0 and matc("lint", src).returncode == 0


@pytest.mark.slow
def test_binding_chain_is_not_nesting(tmp_path):
    """55,000 bindings x_i = x_(i-1) * x_(i-1): 55,001 fragments, nothing nested."""
    src = tmp_path / "chain.mat"
    src.write_text(CONSTRUCTS["binding-chain"](55_000), encoding="utf-8")
    r = matc("compile", "-O0", src, "-t", "json", "-o", tmp_path / "chain.json")
    assert_clean(r)
    assert r.returncode == 0, text(r)[-1000:]
    graph = json.loads((tmp_path / "chain.json").read_text())
    assert len(graph["materials"][0]["fragments"]) == 55_002     # geometry, 55,000 products, output


@pytest.mark.slow
def test_exponential_function_expansion_is_refused_quickly(tmp_path):
    """Each function calls the previous twice: 2**40 fragments if expanded."""
    fns = "fn f0(x) = x\n" + "".join(f"fn f{i}(x) = f{i - 1}(x) + f{i - 1}(x)\n" for i in range(1, 41))
    src = tmp_path / "expo.mat"
    src.write_text(fns + f"material m {{\n    output color(front: f40({GEO}))\n}}\n"
                   "material k {\n    output color(front: min(0.5, f40(1)))\n}\n", encoding="utf-8")
    r = matc("lint", "-f", "json", src, timeout=120)
    assert_clean(r, ok=(1,))
    diags = json.loads(r.stdout)["diagnostics"]
    assert [d["code"] for d in diags] == ["E209", "E209"] and all(d["location"] for d in diags)


def _nested_clamps_json(n: int) -> str:
    frags = [{"id": 1, "fragment": "geometry", "layer_r": "map_u", "layer_g": "map_v", "layer_b": ""}]
    frags += [{"id": i, "fragment": "clamp", "min": True, "red": 0.5, "green": 0.5, "blue": 0.5, "data": i - 1}
              for i in range(2, n + 2)]
    frags.append({"id": n + 2, "fragment": "output", "label": "color", "front": n + 1, "back": None})
    return json.dumps({"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": frags}]})


@pytest.mark.parametrize("n", [200, 5000])
@pytest.mark.slow
def test_import_of_nested_clamps_is_readable_and_compiles_back(tmp_path, n):
    j = tmp_path / "clamps.json"
    j.write_text(_nested_clamps_json(n))
    out = tmp_path / "clamps.mat"
    r = matc("import", j, "-o", out)
    assert_clean(r)
    assert r.returncode == 0, text(r)[-1000:]
    lines = out.read_text(encoding="utf-8").splitlines()
    assert max(len(line) for line in lines) <= 100
    assert max(len(line) - len(line.lstrip()) for line in lines) <= 64
    again = tmp_path / "again.json"
    assert matc("compile", "-O0", out, "-t", "json", "-o", again).returncode == 0
    assert len(json.loads(again.read_text())["materials"][0]["fragments"]) == n + 2


@pytest.mark.slow
def test_fmt_of_deep_min_is_linear(tmp_path):
    """10,000 nested min(): the layout is bounded by the input's size, not its square."""
    src = tmp_path / "min.mat"
    src.write_text("material m {\n    output color(front: " + "min(" * 10_000 + "0.5" + ", 1)" * 10_000 + ")\n}\n")
    size = src.stat().st_size
    r = matc("fmt", src, timeout=120)
    assert_clean(r)
    assert r.returncode == 0
    out = src.read_text()
    assert len(out) < 100 * size
    assert max(len(line) - len(line.lstrip()) for line in out.splitlines()) <= 64
    assert matc("fmt", "--check", src, timeout=120).returncode == 0


_RSS = """
import resource, subprocess, sys
r = subprocess.run([sys.executable, "-m", "matc", "compile", sys.argv[1], "-o", sys.argv[2]])
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(r.returncode, ru.ru_maxrss)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="resource is POSIX")
@pytest.mark.slow
def test_many_functions_compile_in_memory_proportional_to_the_input(tmp_path):
    """2 MiB of `fn fN() = N` (the limit is 16 MiB; 16 MiB measured ~700 MB peak)."""
    src = tmp_path / "fns.mat"
    lines, size, i = [], 0, 0
    while size < 2 * 1024 * 1024:
        lines.append(f"fn f{i}() = {i}\n")
        size += len(lines[-1])
        i += 1
    src.write_text("".join(lines) + "material m {\n    output color(front: f1())\n}\n")
    r = cli_support.process(src, tmp_path / "o.bin", program=(sys.executable, "-c", _RSS), timeout=240)
    status, peak_kib = map(int, r.stdout.split())
    assert status == 0, r.stderr.decode()[-500:]
    assert peak_kib < 100 * 2 * 1024 + 64 * 1024     # under 100 bytes of memory per byte of input, + start-up


@pytest.mark.slow
def test_many_materials_lint(tmp_path):
    src = tmp_path / "many.mat"
    src.write_text("".join(f"material m{i} {{\n    unused = 1\n    output color(front: {i})\n}}\n"
                           for i in range(5000)))
    r = matc("lint", "-f", "json", src)
    assert_clean(r, ok=(0,))
    assert len(json.loads(r.stdout)["diagnostics"]) >= 50


@pytest.mark.parametrize("src", [
    # a ramp point that names the binding the ramp is in
    "material m {\n  b = ramp(light(direct)) {\n    0.0: #000000\n    1.0: b\n  }\n  output color(front: b)\n}\n",
    # through a second binding, and through the error recovery of a missing ':' (fuzz seed 100, mat #1591)
    "material m {\n  a = b * 2\n  b = ramp(light(direct)) {\n    0.0: #000000\n    1.0: a\n  }\n"
    "  output color(front: b)\n}\n",
    "material m {\n  b = ramp(light(direct)) {\n    0.0: #000000\n    1.0   #ffffff\n  }\n"
    "  output color(front: b)\n}\n",
])
def test_a_constant_that_depends_on_itself_is_e110_not_endless(src):
    from matc.frontend.loader import load_source
    loaded = load_source(src, "self.mat")      # used to expand scratch graphs for ever (4 GB in 2 min)
    assert any(d.code == "E110" and "depends on itself" in d.message for d in loaded.diagnostics)


def test_error_recovery_never_deep_copies_the_tree_built_so_far(monkeypatch):
    # Each recovery trial used to deep-copy the parser's value stack (the whole
    # syntax tree so far): quadratic, 49 s for a 100 KB file of 2,000 errors
    # (fuzz seed 100, mat #185).  The trial now copies the stack shallowly and
    # runs no tree builder.
    import lark.parsers.lalr_parser_state as state
    from matc.frontend.parser import parse
    copies = []
    real = state.deepcopy
    monkeypatch.setattr(state, "deepcopy", lambda v, *a: copies.append(1) or real(v, *a))
    src = "material m {\n  a = rgb(1, 1, 1)\n" + "  b = ramp(a) {\n    0.0  #000000\n  }\n" * 200 + \
        "  output color(front: a)\n}\n"
    module, diags = parse(src, "many.mat")
    assert module is not None and len([d for d in diags if d.code == "E100"]) >= 200
    assert copies == []


def test_a_deep_run_ending_does_not_lower_the_limit_under_another():
    """The recursion limit is the interpreter's: two deep runs at once (the
    language server's threads) share it, and the first to end used to put
    back the limit it had found, the default, under the second, which then
    failed half-way."""
    import sys
    import threading

    from matc.system.deep import run_deep

    short_running, long_running, short_done = threading.Event(), threading.Event(), threading.Event()

    def depth(n):
        return 0 if n == 0 else 1 + depth(n - 1)

    def short():                                # begins first, ends while the long one runs
        short_running.set()
        assert long_running.wait(60)
        return 1

    def long():
        long_running.set()
        assert short_done.wait(60)
        return depth(20_000)                    # past the default limit of 1000

    got = []
    default = sys.getrecursionlimit()
    t = threading.Thread(target=lambda: (short_running.wait(60), got.append(run_deep(long))))
    t.start()
    assert run_deep(short) == 1
    short_done.set()
    t.join(120)
    assert got == [20_000]
    assert sys.getrecursionlimit() == default   # put back once the last run ended


def test_deep_work_belongs_to_the_caller_s_run():
    from matc.report import remember_source, source_of
    from matc.system.deep import run_deep
    from matc.system.run_state import run_scope
    with run_scope():
        run_deep(remember_source, "deep.mat", "text")
        assert source_of("deep.mat") == "text"


def _fits(fn, frames: int) -> bool:
    """Whether ``fn()`` runs in ``frames`` frames above this one without a RecursionError."""
    n, f = 0, sys._getframe()
    while f is not None:
        n, f = n + 1, f.f_back
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(n + frames)
    try:
        fn()
        return True
    except RecursionError:
        return False
    finally:
        sys.setrecursionlimit(old)


def test_work_on_a_shallow_text_runs_on_the_caller_s_stack_and_fits_there():
    """run_deep_for: a text of at most SHALLOW_NESTING brackets and minus
    signs is worked on by the calling thread (no thread to start), one with
    more, or a caller near its recursion limit, on a deep thread; and the
    formatter lays out every construct as deep as such a text nests in
    fewer than SHALLOW_FRAMES frames."""
    import threading
    from matc.frontend.format import _format
    from matc.system import deep
    me = threading.current_thread()
    assert deep.run_deep_for("(" * deep.SHALLOW_NESTING, threading.current_thread) is me
    assert deep.run_deep_for("(" * (deep.SHALLOW_NESTING - 1) + "-", threading.current_thread) is me
    assert deep.run_deep_for("(" * deep.SHALLOW_NESTING + "[", threading.current_thread) is not me

    def near_the_limit(n):
        return deep.run_deep_for("()", threading.current_thread) if n == 0 else near_the_limit(n - 1)
    assert near_the_limit(deep._frames_left() - deep.SHALLOW_FRAMES + 5) is not me
    for name, construct in CONSTRUCTS.items():      # as deep as a shallow text nests (chains: 100 long)
        n = 1
        while n < 100 and sum(map(construct(n + 1).count, "([{-")) <= deep.SHALLOW_NESTING:
            n += 1
        text = construct(n)
        assert _fits(lambda: _format(text, "x.mat"), deep.SHALLOW_FRAMES), name


# --------------------------------------------------------------------------- deep nesting through every reader and command

def _clamps(n):
    return "material m {\n  output color(front: " + "clamp(" * n + "rgb(1, 1, 1)" + ")" * n + ")\n}\n"


def _deep_bytes(n):
    """A graph of ``n`` nested clamps, as protocol bytes (compiled by matc itself)."""
    def make(tmp_path):
        (tmp_path / "src.mat").write_text(_clamps(n))
        run = rs.run_guarded(cwd=tmp_path, argv=["compile", "src.mat", "--target", "bytes", "-O0", "-o", "deep.bin"], timeout=60)
        if run.status != 0:
            pytest.skip(f"matc cannot compile {n} nested clamps to make the input: {run.err[:200]!r}")
        (tmp_path / "src.mat").unlink()
        return "deep.bin"
    return make


def _text(name, text):
    def make(tmp_path):
        (tmp_path / name).write_text(text)
        return name
    return make


DEEP_INPUTS = {
    "mat-min-80000": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "min(" * 80000 + "1"
                           + ", 2)" * 80000 + ")\n}\n"),
    "mat-min-1600": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "min(" * 1600 + "1"
                          + ", 2)" * 1600 + ")\n}\n"),
    "mat-parens-at-limit": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "(" * MAX_NESTING
                                 + "1" + ")" * MAX_NESTING + ")\n}\n"),
    "mat-clamps-2000": _text("d.mat", _clamps(2000)),
    "mat-chain-20000": _text("d.mat", "material m {\n  x0 = rgb(1, 1, 1)\n" + "".join(
        f"  x{i} = x{i - 1} * x{i - 1}\n" for i in range(1, 20000)) + "  output color(front: x19999)\n}\n"),
    "json-arrays-100000": _text("d.json", '{"format": "matc-graph", "version": 1, "materials": '
                                + "[" * 100000 + "]" * 100000 + "}"),
    "json-objects-100000": _text("d.json", '{"format": "matc-graph", "version": 1, "materials": [{"name": "m", '
                                 '"fragments": [{"id": 1, "fragment": "color", "red": ' + '{"a": ' * 100000 + "0"
                                 + "}" * 100000 + "}]}]}"),
    "vml-elements-100000": _text("d.vml", '<?xml version="1.0"?><vml version="1.0">' + "<a>" * 100000
                                 + "</a>" * 100000 + "</vml>"),
    "bytes-clamps-200": _deep_bytes(200),
    "bytes-clamps-5000": _deep_bytes(5000),
}
#: What the front end finds in a deep input, and at which line: 80,000 nested min() are 80,002 fragments, more
#: than 16-bit ids number (E209, found while lowering).
DEEP_DIAGNOSTIC = {"mat-min-80000": ("E209", 2)}
DEEP_COMMANDS = {"compile-json": ["compile", "P", "--target", "json"], "compile-glsl": ["compile", "P", "--target",
                                                                                        "glsl"],
                 "lint": ["lint", "P"], "import": ["import", "P"], "fmt-check": ["fmt", "--check", "P"],
                 "bake": ["bake", "P", "-o", "o.png", "--size", "2", "-q"]}


@pytest.mark.parametrize("command", list(DEEP_COMMANDS))
@pytest.mark.parametrize("case", list(DEEP_INPUTS))
@pytest.mark.slow
def test_deep_nesting_is_handled_or_refused_with_a_diagnostic(case, command, tmp_path):
    if command == "fmt-check" and not case.startswith("mat-"):
        pytest.skip("fmt reads matc source only")
    if command in ("compile-glsl", "bake", "import") and case in DEEP_DIAGNOSTIC:
        # one reader and one front end under every command (matc.run): a run
        # refused there is compile-json's again (~5 CPU s each at 80,000 levels)
        pytest.skip("refused by the front end before any back end: compile-json's run, again")
    path = DEEP_INPUTS[case](tmp_path)
    size = (tmp_path / path).stat().st_size
    argv = [path if a == "P" else a for a in DEEP_COMMANDS[command]]
    before = rs.snapshot(tmp_path)
    # 80,000 levels take fmt --check ~6 CPU s on a 2-core machine: the guard is for runs that never end
    run = rs.run_guarded(cwd=tmp_path, argv=argv, timeout=120)
    rs.assert_kept(run, input_bytes=size, names=(path,))
    assert not rs.touched(before, rs.snapshot(tmp_path), ("o.png",))
    if case in DEEP_DIAGNOSTIC and command in ("lint", "compile-json", "compile-glsl", "bake"):
        # the front end's finding, at its line, and no other (an 80,000-deep run costs ~10 CPU s: none is run twice)
        code, line = DEEP_DIAGNOSTIC[case]
        assert run.status == 1 and re.findall(rb"\[([EW]\d{3})\]", run.out + run.err) == [code.encode()], run.text
        assert f"{path}:{line}:".encode() in run.out + run.err, run.text


# --------------------------------------------------------------------------- the deep stack under an address-space limit

@pytest.mark.parametrize("argv", [["lint", "m.mat"], ["compile", "m.mat", "-t", "json", "-o", "out.json"],
                                  ["fmt", "--check", "m.mat"]])
def test_under_an_address_space_limit_the_deep_stack_gives_way(tmp_path, argv):
    """A 512 MiB thread stack cannot be mapped under ``ulimit -v`` of a few
    hundred MiB (nor in a child forked from a large test process): that was
    RuntimeError "can't start new thread" for every command, lint included."""
    (tmp_path / "m.mat").write_text(rs.GOOD_MAT)
    run = rs.run_subprocess(argv, cwd=tmp_path, memory_bytes=450 << 20)    # a fresh process: its own size
    rs.assert_kept(run)
    assert run.status == 0, run.text
