"""The fuzz readers of what a project brings along besides its materials
(bench/fuzz_all.py runs them with the others):

- config: a ``matc.toml`` or ``pyproject.toml`` of hostile keys, types and
  values (every spelling of ``[tool.matc]``, build manifests whose outputs
  point out of the project), read by lint, compile, bake and build;
- cache: lint cache entries, written by one lint and then mutated (valid
  JSON of the wrong shape, broken bytes, a pickle), read back by a second;
- builtin: the math built-ins with arguments at the numeric extremes, under
  every kind of ``--approx-error``;
- fix: ``lint --fix`` and ``--diff`` over mutated sources, a file or a
  folder of them; a second ``--fix`` must change nothing (a fix converges).

Each case is made from its own random generator alone (fuzz_all.make_case).
The project lives in ``proj/`` of the case directory, so a write that
leaves the project (``../x``) is still inside what the harness watches.
"""
from __future__ import annotations

import json
import pickle
import random

import robust_support as rs

CONTROL = "\x1b]0;pwned\x07\x1b[2J\x1b[31m\x9b\u202e\x00\r"
NUMBERS = (0.0, -0.0, 1.0, -1.0, 0.5, 1e-9, 1e-300, 5e-324, 1e308, float("inf"), float("-inf"), float("nan"),
           2.0 ** 53, 1e-3, 1 / 1024, 0.1)
INTS = (0, 1, -1, 7, 2 ** 31, 2 ** 63 - 1, 10 ** 400)
STRINGS = ("", "error", "warning", "note", "never", "W401", "W", "ALL", "E100", "*", "**/*.mat", "../..", "/",
           "/etc", "x" * 300, CONTROL, "\udcff", "build/{material}.png", "../../etc/x_{material}.png",
           "/tmp/matc-fuzz-abs-{material}.png", "{bogus}", "out/{material}_{map}.{ext}", "../victim.txt",
           "/proc/self/environ", "sub", ".", "1e-300", "nan")

LINT_KEYS = ("select", "ignore", "per-file-ignores", "fail-on", "exclude", "extend-exclude", "import-path",
             "approx-error", "bogus-key")
GOOD_VALUES = {
    "select": [["ALL"], ["W4"], ["W401", "N121"]], "ignore": [["W401"], ["W"], []],
    "per-file-ignores": [{"*.mat": ["W401"]}, {"sub/*": ["ALL"]}], "fail-on": ["error", "warning", "never"],
    "exclude": [["build"], ["*.mat"]], "extend-exclude": [["sub"]], "import-path": [["lib"], ["."], ["../"]],
    "approx-error": [0.001, 0.01, 1e-6, 0.5], "bogus-key": [1],
}

MAT = """import "common.mat"

material m {
    uv = geometry("map_u", "map_v", "")
    unused = rgb(1, 0, 0)
    w = sin(uv * 6.283) * 0.5 + 0.5
    output color(front: w * light(), back: uv)
}
"""
COMMON = "fn half(x) = x * 0.5\n"

# --------------------------------------------------------------------------- TOML text


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        o = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif o < 0x20 or o == 0x7F or 0xD800 <= o < 0xE000:
            out.append(f"\\u{o if o < 0xD800 else 0xFFFD:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else "inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_string(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    return '""'


def _hostile_value(rng: random.Random):
    return rng.choice([rng.choice(NUMBERS), rng.choice(INTS), rng.choice(STRINGS), [], {}, True,
                       [rng.choice(STRINGS)], {"a": 1}, [[1]], [rng.choice(NUMBERS)],
                       {rng.choice(STRINGS): [rng.choice(STRINGS)]}])


def _lint_table(rng: random.Random) -> dict:
    table = {}
    for key in rng.sample(LINT_KEYS, rng.choice((1, 2, 3, 4))):
        table[key] = rng.choice(GOOD_VALUES[key]) if rng.random() < 0.5 else _hostile_value(rng)
    return table


def _build_table(rng: random.Random) -> dict:
    target = {"sources": rng.choice([["m.mat"], ["*.mat"], ["../*.mat"], ["/etc/passwd"], [rng.choice(STRINGS)]]),
              "maps": rng.choice([["color"], ["displacement"], ["color", "bogus"], []]),
              "sizes": rng.choice([["2"], ["2x1"], ["0"], ["99999999"], [rng.choice(STRINGS)]]),
              "formats": rng.choice([["png"], ["exr"], ["tx"], ["bogus"]])}
    if rng.random() < 0.5:
        target["out"] = rng.choice(STRINGS[16:25])
    if rng.random() < 0.3:
        target[rng.choice(("samples", "precision", "engine", "time", "bogus"))] = _hostile_value(rng)
    table = {"target": [target]}
    if rng.random() < 0.5:
        table["out"] = rng.choice(STRINGS[16:25])
    if rng.random() < 0.3:
        table["record"] = rng.choice(("../victim.txt", "/tmp/matc-fuzz-record.json", "build/r.json", CONTROL))
    return table


def _lines(prefix: str, table: dict) -> list[str]:
    """``table`` as TOML under ``[prefix]`` (its array of tables as such)."""
    lines = [f"[{prefix}]"] if prefix else []
    arrays = {}
    for k, v in table.items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v) and k == "target":
            arrays[k] = v
        else:
            lines.append(f"{_toml_string(k) if not k.replace('-', '').isalnum() else k} = {toml_value(v)}")
    for k, items in arrays.items():
        for item in items:
            lines.append(f"[[{prefix + '.' if prefix else ''}{k}]]")
            lines += [f"{name} = {toml_value(v)}" for name, v in item.items()]
    return lines


def config_text(rng: random.Random) -> tuple[str, bytes]:
    """A configuration file's name and bytes."""
    lint = _lint_table(rng)
    build = _build_table(rng) if rng.random() < 0.4 else None
    name = rng.choice(("matc.toml", "pyproject.toml"))
    if name == "matc.toml":
        lines = _lines("", lint) + (_lines("build", build) if build else [])
    else:
        spelling = rng.randrange(4)
        if spelling == 0:
            lines = _lines("tool.matc", lint) + (_lines("tool.matc.build", build) if build else [])
        elif spelling == 1:
            lines = _lines('tool."matc"', lint)
        elif spelling == 2:
            lines = ["[tool]", f"matc = {toml_value(lint)}"]
        else:
            lines = ["[project]", 'name = "x"'] + [f"tool.matc.{k} = {toml_value(v)}" for k, v in lint.items()]
    data = ("\n".join(lines) + "\n").encode("utf-8", "surrogateescape")
    if rng.random() < 0.15:
        from fuzz_all import mutate_bytes
        data = mutate_bytes(rng, data, 1)
    if rng.random() < 0.03:
        data = b"\xef\xbb\xbf" + data
    return name, data


def gen_config_case(rng: random.Random, index: int):
    from fuzz_all import Case
    name, data = config_text(rng)
    deep = "d/" * rng.choice((1, 1, 1, 3, 1100)) if rng.random() < 0.05 else ""
    files = {f"proj/{name}": data, f"proj/{deep}m.mat": MAT.encode(), f"proj/{deep}common.mat": COMMON.encode()}
    if rng.random() < 0.3:          # a config nearer the file than the project's
        sub_name, sub_data = config_text(rng)
        files[f"proj/{deep}{sub_name}"] = sub_data
    src = f"proj/{deep}m.mat"
    c = rng.choice(("lint", "lint", "lint-dir", "compile", "bake", "build", "fix"))
    outputs: tuple = ()
    if c == "lint":
        argv = ["lint", src, "-f", rng.choice(("text", "json", "sarif"))]
    elif c == "lint-dir":
        argv = ["lint", "proj"]
    elif c == "compile":
        argv = ["compile", src, "-t", "json"]
    elif c == "bake":
        argv, outputs = ["bake", src, "-o", "proj/o.png", "--size", "2", "--samples", "1", "-q"], ("proj/o.png",)
    elif c == "fix":
        argv, outputs = ["lint", "--fix", src], (src,)
    else:
        argv = ["build", f"proj/{name}", "-q", "-j", "1"]
        # a manifest may name any output and record inside the project (fuzz
        # config #1032, seed 1: out = "\ufffd" puts the record at proj/); its
        # inputs there must stay as they were (fuzz_all checks that)
        outputs = ("proj",)
    if rng.random() < 0.3:
        argv += rng.choice((["--approx-error", rng.choice(("1e-300", "0", "nan", "9" * 400, "0.01", "-1"))],
                            ["--ignore", "W401"], ["--select", "ALL"], ["--isolated"], ["--fail-on", "never"]))
    # a tree 1,100 folders deep takes seconds to make, walk twice and clear on a loaded machine
    return Case("config", index, argv, files, b"", outputs, True, f"proj/{name}", allowance=deep.count("/") / 50)

# --------------------------------------------------------------------------- cache entries


def mutate_entry(rng: random.Random, data: bytes) -> bytes:
    """A cache entry changed: a JSON entry as a tree (the wrong shape), or
    its bytes, or a pickle that would run code were it ever loaded."""
    from fuzz_all import mutate_bytes, mutate_tree
    r = rng.random()
    if r < 0.05:
        return pickle_payload()
    if r < 0.65:
        try:
            doc = json.loads(data)
        except (ValueError, UnicodeDecodeError):
            return mutate_bytes(rng, data)
        doc = mutate_tree(rng, doc, rng.choice((1, 2, 3)))
        text = json.dumps(doc, allow_nan=True)
        return text.encode("utf-8", "surrogateescape")
    return mutate_bytes(rng, data)


def pickle_payload() -> bytes:
    """Lark's cache layout (a line, then the pickle) around an object whose
    unpickling runs code."""
    return b"x\n" + pickle.dumps(_Payload(), protocol=2)


class _Payload:
    """Unpickled, it creates PWNED in the current directory (the case's):
    the harness sees the file."""

    def __reduce__(self):
        return (open, ("PWNED", "w"))


def gen_cache_case(rng: random.Random, index: int):
    from fuzz_all import Case
    text = MAT if rng.random() < 0.7 else rs.GOOD_MAT
    files = {"m.mat": text.encode(), "common.mat": COMMON.encode()}
    argv = ["lint", "m.mat", "-f", rng.choice(("text", "json", "sarif", "github"))]
    if rng.random() < 0.2:
        argv += ["--select", "ALL"]
    return Case("cache", index, argv, files, b"", ("cache",), True, None,
                env={"MATC_CACHE_DIR": "cache"}, warmup=(list(argv),), cache_seed=rng.randrange(1 << 30))

# --------------------------------------------------------------------------- built-ins


ARGS = ("u", "v", "uv", "n", "t", "5e-324", "1e-300", "1e308", "-1e308", "1e6", "1000", "10000", "0", "-0",
        "0.5", "2", "3", "7.5", "-2", "1e-7", "6.283", "(u * 1e6)", "(u * 1e-300)", "(v - 0.5)", "(n * 1e308)",
        "clamp(u, 0, 1e-300)", "saturate(n)", "(u * 5e-324)", "transparency()",
        "smoothstep(0.2, 0.8, transparency())", "(u / 5e-324)")
CALLS = (("sin", 1), ("cos", 1), ("sqrt", 1), ("abs", 1), ("floor", 1), ("fract", 1), ("saturate", 1),
         ("mod", 2), ("pow", 2), ("min", 2), ("max", 2), ("step", 2), ("smoothstep", 3), ("remap", 5))
APPROX = ("1e-300", "1e-9", "1e-6", "0.001", "0.5", "1", "2", "0", "-1", "nan", "inf", "9" * 400, "5e-324",
          "1e308", "0x10", "")


def _builtin_expr(rng: random.Random, depth: int = 0) -> str:
    name, arity = rng.choice(CALLS)
    args = [(_builtin_expr(rng, depth + 1) if depth < 2 and rng.random() < 0.25 else rng.choice(ARGS))
            for _ in range(arity)]
    if rng.random() < 0.05:
        args = args[:-1] if len(args) > 1 else args + ["1"]       # the wrong number of arguments
    return f"{name}({', '.join(args)})"


def gen_builtin_case(rng: random.Random, index: int):
    from fuzz_all import Case
    lines = ['    uv = geometry("map_u", "map_v", "")', "    u = uv", "    v = uv",
             "    n = noise(perlin, uv * 8)", "    t = transparency()"]
    lines += [f"    b{i} = {_builtin_expr(rng)}" for i in range(rng.choice((1, 1, 2, 3)))]
    total = " + ".join(f"b{i}" for i in range(len(lines) - 5))
    text = "material m {\n" + "\n".join(lines) + f"\n    output color(front: {total})\n}}\n"
    files = {"m.mat": text.encode()}
    c = rng.choice(("compile", "lint", "bake"))
    outputs: tuple = ()
    if c == "compile":
        argv = ["compile", "m.mat", "-t", rng.choice(("json", "glsl", "bytes"))]
    elif c == "lint":
        argv = ["lint", "m.mat"]
    else:
        argv, outputs = ["bake", "m.mat", "-o", "o.exr", "--size", "2", "--samples", "1", "-q"], ("o.exr",)
    if rng.random() < 0.6:
        argv += ["--approx-error", rng.choice(APPROX)]
    return Case("builtin", index, argv, files, b"", outputs, "bytes" not in argv, "m.mat")

# --------------------------------------------------------------------------- lint --fix


def gen_fix_case(rng: random.Random, index: int, seeds):
    from fuzz_all import Case, mutate_mat
    base = MAT if rng.random() < 0.4 else rng.choice(seeds.mat)
    text = mutate_mat(rng, base) if rng.random() < 0.7 else base
    files = {"m.mat": text.encode("utf-8", "surrogateescape"), "common.mat": COMMON.encode()}
    if rng.random() < 0.2:          # two files that import each other
        files["a.mat"] = b'import "b.mat"\nfn fa(x) = x\nmaterial a { k = 1 output color(front: fa(1)) }\n'
        files["b.mat"] = b'import "a.mat"\nfn fb(x) = x\nmaterial b { k = 2 output color(front: fb(2)) }\n'
    target = rng.choice(("m.mat", "m.mat", "."))
    mode = rng.choice(("--fix", "--fix", "--diff"))
    argv = ["lint", mode, target]
    if rng.random() < 0.2:
        argv += rng.choice((["--ignore", "W401"], ["--select", "W402"], ["--isolated"]))
    outputs = (() if mode == "--diff" else ("m.mat", "a.mat", "b.mat", "common.mat") if target == "." else
               ("m.mat",))
    return Case("fix", index, argv, files, b"", outputs, True, "m.mat", again=mode == "--fix")
