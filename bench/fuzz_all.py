"""Fuzz every reader and command of matc, in-process, and check the promises
every run must keep (README "Exit status"; issue 8):

- no exception escapes ``matc.cli.main`` but SystemExit, and the status is 0, 1 or 2;
- no ``internal error``, no traceback, no MemoryError (the worker runs under
  RLIMIT_AS, --memory-gib, default 4);
- bounded output: diagnostics <= 64 KiB + 32 x input bytes, everything written
  (compiled outputs included) <= 64 KiB + 256 x input bytes
  (tests/robust_support.py says why);
- no raw control character (ESC, BEL, C1...) on stderr, nor on stdout where
  it is text; no value of the process environment in any output;
- bounded time: a case that uses more than --timeout CPU seconds (default
  10; the worker's and its children's), plus SECONDS_PER_MIB for each MiB of
  input, is a hang (matc's work is linear in its input, but a 1.4 MB file of
  55,000 bindings takes import ~60 s to parse, lower, lint, decompile, format
  and re-check: that is slow, not hung).  CPU time, because on a machine
  shared with other work wall time says little about matc (at a load average
  of 20 on 2 cores a case gets a tenth of a core).  A case blocked without
  using the CPU (a FIFO, a lock) is a hang once it is past its bound on the
  clock and its CPU time has not moved for STALL_SECONDS; past WALL_FACTOR
  times the bound on the clock, any case is (where psutil is missing, the
  clock alone decides, at the bound);
- no file touched in the scratch directory but the requested outputs.

    python bench/fuzz_all.py --count 100000 --seed 1 --jobs 2
    python bench/fuzz_all.py --reader mat --budget 60 --failures /tmp/fuzz-failures
    python bench/fuzz_all.py --reader bytes --case 1234          # replay one case, verbosely

Readers: bytes (protocol streams), json (matc JSON), vml, mat (.mat source),
scene (scene files), cli (command lines), and what a project brings besides
its materials (bench/fuzz_project.py): config (matc.toml, pyproject.toml and
build manifests), cache (lint cache entries, mutated between two lints),
builtin (math built-ins at the numeric extremes, any --approx-error) and fix
(lint --fix/--diff; a second --fix must change nothing).  Each case is generated from
(seed, reader, index) alone, so a failure is replayed with --case.  Cases run
in one worker process per reader (fork); the parent kills a worker whose case
runs past the timeout and goes on with the next case.  A failing input is
written under --failures (with the command line, and a minimised input when a
few hundred reruns find one), to be turned into a regression test.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import json
import multiprocessing
import os
import random
import re
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))      # a fork server's workers import this module by name

import robust_support as rs  # noqa: E402
import fuzz_project as fp  # noqa: E402

READERS = ("bytes", "json", "vml", "mat", "scene", "cli", "config", "cache", "builtin", "fix")
SECRET = "MATC_FUZZ_SECRET_7c1e9f"
SECONDS_PER_MIB = 60.0     # CPU time allowed per MiB of input on top of --timeout
STALL_SECONDS = 15.0       # a case past its bound whose CPU time stands still this long is blocked
WALL_FACTOR = 20.0         # wall time, in bounds, after which any case is hung

# --------------------------------------------------------------------------- seeds


def _golden_streams() -> list[list[list[str]]]:
    """tests/golden/wire/*.hex as commands of hex fields (one command a line)."""
    streams = []
    for p in sorted((ROOT / "tests/golden/wire").glob("*.hex")):
        cmds = []
        for line in p.read_text().splitlines():
            line = line.split("#", 1)[0].replace("|", " ").split()
            if line:
                cmds.append(line)
        if cmds:
            streams.append(cmds)
    return streams


def _texts(pattern_dirs) -> list[str]:
    out = []
    for d, glob in pattern_dirs:
        out += [p.read_text(encoding="utf-8", errors="replace") for p in sorted(Path(d).glob(glob))]
    return out


@dataclass
class Seeds:
    streams: list
    json_docs: list
    vml: list
    mat: list


def load_seeds() -> Seeds:
    mat = _texts([(ROOT / "matc" / "data" / "stdlib_materials", "*.mat"), (ROOT / "tests/golden/glsl", "*.mat"),
                  (ROOT / "tests/golden/import", "*.mat")]) or [rs.GOOD_MAT]
    docs = [json.loads(t) for t in _texts([(ROOT / "tests/golden/json", "*.json")])]
    shared = next((d for d in (ROOT.parent / "shared/vml", ROOT.parents[1] / "shared/vml") if d.is_dir()), None)
    vml = _texts(([(shared, "*.vml")] if shared else []) + [(ROOT / "tests/fixtures", "**/*.vml")]) + [_MINI_VML]
    return Seeds(_golden_streams() or [["44 00000005 0001 00 " + "0" * 48]], docs or [{}], vml, mat)


_MINI_VML = """<?xml version="1.0"?>
<vml version="1.0">
<node-material id="n1" name="m">
  <fragments>
    <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>
    <fragment-color id="f1"><color>0.5 0.5 0.5</color></fragment-color>
  </fragments>
</node-material>
<node-bitmap id="n4" name="b"><dimensions>2 2 1</dimensions>
  <layers><layer-uint8 name="col_r">0 64 128 255</layer-uint8></layers></node-bitmap>
</vml>
"""

SCENE_MAT = '''material m {
  g = geometry("map_u", "map_v")
  t = texture(4, g)
  a = alternative(t, rgb(1, 0, 0))
  c = geometry("color_r", "color_g", "color_b")
  output color(front: a * light(), back: c)
  output displacement(front: noise(perlin, g))
}
'''

SCENE = {
    "version": 1, "outputs": {"color": ["front"]},
    "layers": {"map_u": "u", "map_v": "v", "vertex": "position", "color_r": 0.5, "uvw": [1, 2, 3], "crease": None},
    "bitmaps": {"4": "wood.png"}, "alternative": "auto", "alternatives": {"a": "b"},
    "lights": [{"type": "directional", "direction": [0, 0, 2], "color": 0.5},
               {"type": "point", "position": [0, 0, 3], "color": [1, 1, 1]}],
    "environment": {"type": "sky", "zenith": [1, 1, 1], "ground": 0},
    "normal": [0, 0, 1], "view": [0, 0, 1], "up": [0, 1, 0], "time": 1.5, "animations": {"pulse": 0.25},
}

# --------------------------------------------------------------------------- hostile values

CONTROL = "\x1b]0;pwned\x07\x1b[2J\x1b[31m\x9b\u202e\x00\r"
HUGE_NUMBERS = ("1e999", "-1e999", "1e308", "5e-324", "1e-400", "9" * 400, "0x7fffffff", "nan", "inf",
                "-0", "1e30", "16777217", "4294967296", "18446744073709551616", "-2147483649", "1.5e+",
                "0.0000000000000000000001")
INTERESTING_BYTES = (0x00, 0x01, 0x02, 0x03, 0x07, 0x09, 0x0A, 0x0F, 0x10, 0x1B, 0x2E, 0x44, 0x5D,
                     0x7F, 0x80, 0xFE, 0xFF)


def hostile_string(rng: random.Random) -> str:
    return rng.choice(["", " ", CONTROL, "a" * rng.choice((64, 300, 5000)), "../../../../etc/passwd",
                       "/proc/self/environ", "\udcff\udcfe", "\u0000", "%s%n", "{}", "名前", "\ufeff",
                       "$(id)", "\n" * 3, rng.choice(HUGE_NUMBERS)])


def mutate_bytes(rng: random.Random, data: bytes, rounds: int | None = None) -> bytes:
    b = bytearray(data)
    for _ in range(rounds or rng.choice((1, 1, 2, 3, 8))):
        op = rng.randrange(8)
        i = rng.randrange(len(b) + 1) if b else 0
        if op == 0 and b:
            b[min(i, len(b) - 1)] ^= 1 << rng.randrange(8)
        elif op == 1 and b:
            b[min(i, len(b) - 1)] = rng.choice(INTERESTING_BYTES)
        elif op == 2:
            del b[i:i + rng.choice((1, 2, 4, 16, 256))]
        elif op == 3:
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.choice((1, 2, 4, 8))))
        elif op == 4 and b:
            j = rng.randrange(len(b))
            chunk = b[j:j + rng.choice((1, 8, 64, 512))]
            b[i:i] = chunk * rng.choice((1, 2, 16, 200))
        elif op == 5:
            del b[i:]
        elif op == 6:
            b[i:i] = rng.choice((CONTROL.encode(), b"\xff\xfe", b"\xef\xbb\xbf", b"\r\n", b"\x00" * 8))
        elif b:
            j = rng.randrange(len(b))
            b[i:i + 4], b[j:j + 4] = b[j:j + 4], b[i:i + 4]
    return bytes(b[:1 << 20])

# --------------------------------------------------------------------------- readers


@dataclass
class Case:
    """One run: the files to write in the case directory, the command line, stdin."""
    reader: str
    index: int
    argv: list
    files: dict = field(default_factory=dict)      # relative path -> bytes
    stdin: bytes = b""
    outputs: tuple = ()                             # relative paths the run may write
    text_stdout: bool = True                        # check stdout for raw controls
    primary: str | None = None                      # the file a minimiser may shrink
    env: dict = field(default_factory=dict)         # environment of the runs (relative paths: in the case dir)
    warmup: tuple = ()                              # command lines run first, unwatched (a cache to fill)
    cache_seed: int | None = None                   # mutate what the warm-up left in $MATC_CACHE_DIR
    again: bool = False                             # run twice: the second run must change nothing
    allowance: float = 0.0                          # seconds on top of the timeout (making a deep tree)


def _material_command(rng: random.Random, path: str, kind: str) -> tuple[list, tuple, bool]:
    """A command that reads ``path``: its argv, the outputs it may write, and
    whether its stdout is text."""
    fmt_flag = ["--input-format", kind] if rng.random() < 0.3 else []
    c = rng.choices(["compile", "lint", "import", "fmt", "bake", "preview", "bench"],
                    weights=(30, 30, 20, 6, 8, 3, 3))[0]
    if c == "compile":
        target = rng.choice(["bytes", "json", "glsl"])
        argv = ["compile", path, "--target", target, *fmt_flag]
        if rng.random() < 0.2:
            argv += ["-O0"]
        if rng.random() < 0.1:
            argv += ["--emit", "ir"]
        if target == "glsl" and rng.random() < 0.5:
            argv += ["--glsl-form", rng.choice(["functions", "fragment", "compute", "points"])]
        return argv, (), target != "bytes" or "--emit" in argv
    if c == "lint":
        return ["lint", path, "--format", rng.choice(["text", "json", "sarif", "github"]), *fmt_flag], (), True
    if c == "import":
        if rng.random() < 0.3:
            return ["import", path, "-o", "out.mat", *fmt_flag], ("out.mat", "out.n"), True
        return ["import", path, *fmt_flag], (), True
    if c == "fmt":
        check = rng.choice([["--check"], ["--diff"], []])
        return ["fmt", *check, path], ((path,) if not check else ()), False
    if c == "bake":
        out = rng.choice(["o.exr", "o.png"])
        return (["bake", path, "-o", out, "--size", rng.choice(["1", "2", "3x2"]), "--samples",
                 rng.choice(["1", "4"]), "-q", *fmt_flag], (out,), True)
    if c == "preview":
        return ["preview", path, "-o", "p.png", "--size", "4", "--samples", "1", *fmt_flag], ("p.png",), True
    return (["bench", path, "--sizes", "2", "--samples", "1", "--memory", "off", "--precision", "float32",
             *fmt_flag], (), True)


def _hex_stream(cmds) -> bytes:
    return bytes.fromhex("".join("".join(c) for c in cmds))


def gen_bytes(rng: random.Random, seeds: Seeds) -> tuple[bytes, str]:
    cmds = [list(c) for c in rng.choice(seeds.streams)]
    r = rng.random()
    if r < 0.08:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600))), "bin"
    if r < 0.6:                                    # field-aware: one field of one command
        for _ in range(rng.choice((1, 1, 2, 4))):
            c = rng.choice(cmds)
            k = rng.randrange(len(c))
            n = len(c[k]) // 2
            v = rng.choice([bytes([rng.choice(INTERESTING_BYTES)]) * n, bytes(rng.randrange(256) for _ in range(n)),
                            (0xFFFFFFFF).to_bytes(4, "big")[-n:] if n else b"",
                            rng.randrange(256).to_bytes(1, "big") * n])
            c[k] = v[:n].hex().rjust(2 * n, "0")
    elif r < 0.8:                                  # command-aware: repeat, drop, splice
        op = rng.randrange(3)
        if op == 0:
            c = rng.choice(cmds)
            cmds += [c] * rng.choice((2, 50, 250, 1000))
        elif op == 1 and len(cmds) > 1:
            del cmds[rng.randrange(len(cmds))]
        else:
            cmds += rng.choice(seeds.streams)
    data = _hex_stream(cmds)
    if r >= 0.6 or rng.random() < 0.3:
        data = mutate_bytes(rng, data)
    return data, rng.choice(["bin", "bin", "bytes", "verse", "dat"])


_WRONG = ([], {}, "", "x", 0, -1, 1.5, 1e308, True, None, 2 ** 70, [[[]]], {"": {}}, [None], CONTROL)


_DEEP = re.compile(r'"__deep_(list|dict)_(\d+)__"')


def _deep(depth: int, list_like: bool = True) -> str:
    """A marker that _dump turns into ``depth`` nested lists or objects (built
    as text: a real value that deep cannot be copied or dumped recursively)."""
    return f"__deep_{'list' if list_like else 'dict'}_{depth}__"


def _undeep(m) -> str:
    n = int(m.group(2))
    return "[" * n + "0" + "]" * n if m.group(1) == "list" else '{"a":' * n + "0" + "}" * n


def mutate_tree(rng: random.Random, doc, rounds: int = 0):
    """A copy of a JSON value with a few nodes replaced, removed or added."""
    doc = json.loads(json.dumps(doc))
    for _ in range(rounds or rng.choice((1, 1, 2, 3))):
        paths = []

        def walk(v, path):
            paths.append(path)
            if isinstance(v, dict):
                for k in v:
                    walk(v[k], path + (k,))
            elif isinstance(v, list):
                for i, x in enumerate(v):
                    walk(x, path + (i,))
        walk(doc, ())
        path = rng.choice(paths)
        if not path:
            if rng.random() < 0.1:
                doc = copy.deepcopy(rng.choice(_WRONG))
            continue
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        k = path[-1]
        op = rng.randrange(6)
        if op <= 1:
            parent[k] = copy.deepcopy(rng.choice(_WRONG + (_deep(rng.choice((50, 1000, 100000)), rng.random() < 0.5),)))
        elif op == 2:
            parent[k] = hostile_string(rng) if rng.random() < 0.5 else rng.choice(
                (float("nan"), float("inf"), -0.0, 7, 9, 93, 128, 3, 255, 65535, -2 ** 31, 2 ** 32))
        elif op == 3:
            del parent[k]
        elif op == 4 and isinstance(parent, list):
            parent[k:k] = [copy.deepcopy(parent[k]) for _ in range(rng.choice((1, 10, 300)))]
        elif isinstance(parent, dict):
            # Copies: a shared _WRONG value mutated by a later round would make the
            # document circular and change what later cases generate.
            parent[hostile_string(rng) if rng.random() < 0.5 else "extra"] = copy.deepcopy(rng.choice(_WRONG))
    return doc


def _dump(rng: random.Random, doc) -> bytes:
    text = _DEEP.sub(_undeep, json.dumps(doc, allow_nan=True, ensure_ascii=rng.random() < 0.5))
    data = text.encode("utf-8", "surrogateescape")
    return mutate_bytes(rng, data, 1) if rng.random() < 0.15 else data


def gen_json(rng: random.Random, seeds: Seeds) -> tuple[bytes, str]:
    if rng.random() < 0.05:
        depth = rng.choice((100, 1000, 10000, 200000))
        return (b'{"fragment": ' + b"[" * depth + b"]" * depth + b"}"), "json"
    return _dump(rng, mutate_tree(rng, rng.choice(seeds.json_docs))), "json"


_VML_TEXTS = ("VN_M_BLEND_BOGUS", "VN_M_LIGHT_DIRECT", "VN_M_NOISE_PERLIN_ZERO_TO_ONE", "7", "128", "f0", "f999",
              "n1", "true", "false", "maybe", "1 2", "1 2 3 4", "65535 65535 65535", "1.#INF", "-1.#IND",
              "0 0 0", "", "  ", "f1 f1", "n4294967295", "nan nan nan")
_VML_TAGS = ("fragment-color", "fragment-ramp", "fragment-blender", "fragment-texture", "fragment-clamp",
             "fragment-output", "node-material", "node-bitmap", "fragments", "dimensions", "layer-uint8",
             "layer-real64", "point", "col", "min", "data", "type", "mapping", "bitmap", "label", "front")


def mutate_vml(rng: random.Random, text: str) -> str:
    """Element/attribute/text mutations on the text (no parser involved, so
    no entity is ever resolved here)."""
    elems = list(re.finditer(r"<([a-z][a-z0-9_-]*)([^<>]*)>([^<]*)</\1>", text))
    for _ in range(rng.choice((1, 1, 2, 3, 6))):
        op = rng.randrange(9)
        if op <= 2 and elems:                       # a text
            m = rng.choice(elems)
            val = rng.choice(_VML_TEXTS + HUGE_NUMBERS + (hostile_string(rng),))
            text = text[:m.start(3)] + val + text[m.end(3):] if m.end(3) <= len(text) else text
        elif op == 3:                               # an attribute
            text = re.sub(r'(id|name|node|label|target)="[^"]*"',
                          lambda mm: f'{mm.group(1)}="{rng.choice(["n1", "f1", "", "x", "n99999999999", CONTROL, "f" + "9" * 30])}"'
                          if rng.random() < 0.2 else mm.group(0), text)
        elif op == 4 and elems:                     # drop an element
            m = rng.choice(elems)
            text = text[:m.start()] + text[m.end():]
        elif op == 5 and elems:                     # duplicate an element
            m = rng.choice(elems)
            text = text[:m.end()] + m.group() * rng.choice((2, 10, 1000)) + text[m.end():]
        elif op == 6:                               # a whole node duplicated (shared ids)
            nodes = list(re.finditer(r"<node-[a-z]+ .*?</node-[a-z]+>", text, re.S))
            if nodes:
                m = rng.choice(nodes)
                text = text[:m.end()] + m.group() * rng.choice((1, 2, 100)) + text[m.end():]
        elif op == 7:                               # a foreign element
            tag = rng.choice(_VML_TAGS)
            pos = rng.randrange(len(text) + 1)
            text = text[:pos] + f"<{tag}>{rng.choice(_VML_TEXTS)}</{tag}>" + text[pos:]
        else:                                       # rename a tag
            m = rng.choice(elems) if elems else None
            if m:
                tag = rng.choice(_VML_TAGS)
                text = text[:m.start()] + f"<{tag}{m.group(2)}>{m.group(3)}</{tag}>" + text[m.end():]
        elems = list(re.finditer(r"<([a-z][a-z0-9_-]*)([^<>]*)>([^<]*)</\1>", text))
    return text


def _vml_trick(rng: random.Random) -> str:
    bitmap = ('<vml version="1.0"><node-bitmap id="n4" name="big"><dimensions>{d}</dimensions>'
              '<layers><layer-uint8 name="col_r">0 1 2 3</layer-uint8></layers></node-bitmap>'
              '<node-material id="n1" name="m"><fragments><fragment-texture id="f1"><bitmap>n4</bitmap>'
              '<layer_r>col_r</layer_r></fragment-texture><fragment-output id="f0"><label>color</label>'
              '<front>f1</front></fragment-output></fragments></node-material></vml>')
    laughs = "".join(f'<!ENTITY l{i} "{("&l%d;" % (i - 1)) * 10 if i else "lol"}">' for i in range(10))
    return rng.choice([
        bitmap.format(d=rng.choice(["65535 65535 65535", "4294967295 1 1", "0 0 0", "-1 2 1", "2 2 1", "1e9 1 1"])),
        f'<?xml version="1.0"?><!DOCTYPE vml [{laughs}]><vml version="1.0"><node-material id="n1" name="&l9;">'
        '<fragments></fragments></node-material></vml>',
        '<?xml version="1.0"?><!DOCTYPE vml [<!ENTITY e SYSTEM "file:///proc/self/environ">]>'
        '<vml version="1.0"><node-material id="n1" name="&e;"><fragments/></node-material></vml>',
        '<?xml version="1.0"?><!DOCTYPE vml SYSTEM "http://127.0.0.1:9/vml.dtd"><vml version="1.0"/>',
        '<?xml version="1.0"?><!DOCTYPE vml [<!ENTITY % p SYSTEM "file:///etc/passwd"> %p;]><vml/>',
        '<?xml version="1.0" encoding="utf-32"?><vml/>', '<?xml version="1.0" encoding="bogus-x"?><vml/>',
        "<vml>" + "<a>" * 100000 + "</a>" * 100000 + "</vml>",
        '<vml version="1.0">' + "".join(f'<node-material id="n1" name="m{i}"><fragments></fragments>'
                                        '</node-material>' for i in range(rng.choice((2, 1000)))) + "</vml>",
    ])


def gen_vml(rng: random.Random, seeds: Seeds) -> tuple[bytes, str]:
    if rng.random() < 0.1:
        text = _vml_trick(rng)
    else:
        text = mutate_vml(rng, rng.choice(seeds.vml))
    data = text.encode("latin-1", "replace") if "latin1" in text[:60] else text.encode("utf-8", "surrogateescape")
    if rng.random() < 0.1:
        data = mutate_bytes(rng, data, 1)
    return data, rng.choice(["vml", "vml", "xml", "txt"])


_TOKEN = re.compile(r'"(?:[^"\\\n]|\\.)*"|//[^\n]*|#[0-9a-fA-F]+|\d+\.?\d*(?:[eE][+-]?\d+)?|[A-Za-z_]\w*|\s+|.', re.S)
_MAT_WORDS = ("material", "fn", "import", "output", "color", "displacement", "rgb", "light", "noise", "ramp",
              "texture", "geometry", "clamp", "matrix", "mix", "fade", "alternative", "animation", "min", "max",
              "reflection", "transparency", "volume", "view", "perlin", "point", "bogus_enum", "red", "smooth",
              "(", ")", "{", "}", ",", ":", "=", "*", "+", "-", "/", "#zz", "#ffffff", "\n", "let", "0", "1")


def _nested(rng: random.Random) -> str:
    depth = rng.choice((100, 200, 1000, 1600, 10000, 80000))
    form = rng.randrange(5)
    if form == 0:
        e = "min(" * depth + "1" + ", 2)" * depth
    elif form == 1:
        e = "(" * depth + "1" + ")" * depth
    elif form == 2:
        e = "-" * depth + "1"
    elif form == 3:
        e = "clamp(" * min(depth, 2000) + "rgb(1,1,1)" + ")" * min(depth, 2000)
    else:
        e = " + ".join(["1"] * depth)
    return f"material m {{\n  output color(front: rgb(1, 1, 1) * {e})\n}}\n"


def _chain(rng: random.Random) -> str:
    n = rng.choice((1000, 10000, 55000))
    lines = ["  x0 = rgb(1, 1, 1)"] + [f"  x{i} = x{i - 1} * x{i - 1}" for i in range(1, n)]
    return "material m {\n" + "\n".join(lines) + f"\n  output color(front: x{n - 1})\n}}\n"


def _mat_trick(rng: random.Random) -> str:
    return rng.choice([
        _nested(rng), _nested(rng), _chain(rng),
        'import "/proc/self/environ"\n' + rs.GOOD_MAT,
        f'import "{"a" * 300}"\n' + rs.GOOD_MAT,
        f'import "{rng.choice(["../../../etc/passwd", "/etc/hostname", ".", "/dev/zero", "fifo", "x.json"])}"\n'
        + rs.GOOD_MAT,
        f'material m {{ output color(front: noise({rng.choice(["bogus", "", "7", CONTROL])}, 1)) }}\n',
        f'material {"m" * rng.choice((300, 70000))} {{ output color(front: rgb(1,1,1)) }}\n',
        f'material m {{ output "{CONTROL}"(front: rgb(1,1,1)) }}\n// {CONTROL}\n',
        "".join(f"material m{i} {{ output color(front: rgb({i}, 1, 1)) }}\n" for i in range(rng.choice((100, 2000)))),
        "".join(f"fn f{i}() = {i}\n" for i in range(rng.choice((100, 20000)))),
    ])


def mutate_mat(rng: random.Random, text: str) -> str:
    toks = _TOKEN.findall(text)
    for _ in range(rng.choice((1, 1, 2, 3, 5))):
        if not toks:
            toks = [rng.choice(_MAT_WORDS)]
        i = rng.randrange(len(toks))
        op = rng.randrange(7)
        if op == 0:
            del toks[i]
        elif op == 1:
            toks[i:i] = [toks[i]] * rng.choice((1, 2, 50))
        elif op == 2:
            j = rng.randrange(len(toks))
            toks[i], toks[j] = toks[j], toks[i]
        elif op == 3:
            toks.insert(i, rng.choice(_MAT_WORDS))
        elif op == 4:
            nums = [k for k, t in enumerate(toks) if t[:1].isdigit()]
            if nums:
                toks[rng.choice(nums)] = rng.choice(HUGE_NUMBERS)
        elif op == 5:
            names = [k for k, t in enumerate(toks) if t[:1].isalpha()]
            if names:
                k = rng.choice(names)
                toks[k] = rng.choice((toks[k] * 100, "a" * 300, "bogus", toks[k] + "\x1b[31m", "é" * 50))
        else:
            strs = [k for k, t in enumerate(toks) if t.startswith('"')]
            if strs:
                toks[rng.choice(strs)] = '"' + hostile_string(rng).replace('"', "") + '"'
            else:
                toks.insert(i, rng.choice(("\x1b[2J", "\x07", "\x00", "\u202e", "\r")))
    return "".join(toks)


def gen_mat(rng: random.Random, seeds: Seeds) -> tuple[bytes, str]:
    text = _mat_trick(rng) if rng.random() < 0.06 else mutate_mat(rng, rng.choice(seeds.mat))
    data = text.encode("utf-8", "surrogateescape")
    if rng.random() < 0.05:
        data = mutate_bytes(rng, data, 1)
    return data, "mat"


def case_for_input(reader: str, index: int, rng: random.Random, data: bytes, ext: str) -> Case:
    path = f"in.{ext}"
    kind = {"bytes": "bytes", "json": "json", "vml": "vml", "mat": "mat"}[reader]
    if rng.random() < 0.05:                            # through standard input
        argv, outputs, text = _material_command(rng, "-", kind)
        if "fmt" not in argv and "--input-format" not in argv:
            argv += ["--input-format", kind]
        return Case(reader, index, argv, {}, data, outputs, text, None)
    argv, outputs, text = _material_command(rng, path, kind)
    return Case(reader, index, argv, {path: data}, b"", outputs, text, path)


def gen_scene_case(rng: random.Random, index: int) -> Case:
    doc = dict(SCENE)
    if rng.random() < 0.3:
        doc["bitmaps"] = {rng.choice(["4", "x", "-1", "99999999999", ""]): rng.choice(
            ["/proc/self/environ", "../../../etc/passwd", ".", "missing.png", "a" * 300, CONTROL, 7, None])}
    doc = mutate_tree(rng, doc, rng.choice((1, 2, 3)))
    data = _dump(rng, doc)
    files = {"m.mat": SCENE_MAT.encode(), "scene.json": data}
    c = rng.choice(["compile", "lint", "bake", "compile-glsl", "preview"])
    if c == "compile":
        argv = ["compile", "m.mat", "--target", "json", "--scene", "scene.json"]
        return Case("scene", index, argv, files, b"", (), True, "scene.json")
    if c == "compile-glsl":
        argv = ["compile", "m.mat", "--target", "glsl", "--glsl-form", "compute", "--scene", "scene.json"]
        return Case("scene", index, argv, files, b"", (), True, "scene.json")
    if c == "lint":
        return Case("scene", index, ["lint", "m.mat", "--scene", "scene.json"], files, b"", (), True, "scene.json")
    if c == "preview":
        return Case("scene", index, ["preview", "m.mat", "-o", "p.png", "--size", "4", "--samples", "1",
                                     "--scene", "scene.json"], files, b"", ("p.png",), True, "scene.json")
    return Case("scene", index, ["bake", "m.mat", "-o", "o.exr", "--size", "2", "-q", "--scene", "scene.json"],
                files, b"", ("o.exr",), True, "scene.json")


# --------------------------------------------------------------------------- command lines

#: Paths a command line may name: relative to the case directory, where the
#: worker has made them (fixtures/ holds the hostile kinds).
IN_PATHS = ("good.mat", "good.mat", "good.json", "good.vml", "missing.mat", "fixtures", "fixtures/dir.mat",
            "fixtures/empty.mat", "fixtures/huge.mat", "fixtures/ctrl.mat", "fixtures/env-link.mat",
            "/proc/self/environ", "fixtures/null-dev", "-", "", "a" * 300 + ".mat", "\udcff.mat",
            "fixtures/bad\udcff.mat", "good.mat/", "--", "fixtures/fifo")
OUT_PATHS = ("out.x", "-", "good.mat", "fixtures", "fixtures/null-dev", "fixtures/link-out", "o.exr", "o.png",
             "nodir/o.png", "a" * 300 + ".png", "\udcffo.png", "o.tiff", "", ".", "fixtures/empty.mat")
#: Rare paths: a case with one of these may block (a FIFO) or eat memory (an endless device).
OUT_DIRS = ("bm", "fixtures/dir.mat", "good.mat", "fixtures/null-dev", "nodir/deeper")
RARE_PATHS = ("fixtures/fifo", "fixtures/zero-dev")
INTS = ("0", "1", "-1", "4", "-4", "2", "64", "1024", "1025", "1000000000000", "99999999999999999999", "x",
        "", "nan", "1e3", "3x2", "40000x40000", "0x0", "-3x4", "1x1")
FLOATS = ("0", "1.5", "-1", "nan", "inf", "-inf", "1e308", "1e999", "x", "", "0x10")
SPECS = ("u", "v", "position", "normal", "0.5", "1,2,3", "none", "nan", "x", "", "a=b", "4=good.png",
         "4=fixtures/fifo", "4=/proc/self/environ", "map_u=u", "k=1,-1,0", "directional:0,0,1",
         "point:0,0,1:1,1,1", "directional:0,0,0", "uniform:1,1,1", "sky:1,1,1:0,0,0", "image:fixtures",
         "image:missing.exr", "4=fixtures/null-dev", "map_u=" + "a" * 300, CONTROL)

OPTIONS = {
    "compile": {"-t": ("bytes", "json", "glsl", "x"), "-o": "out", "-O": ("0", "1", "2", "-1", "x"),
                "--emit": ("target", "ir", "x"), "--node-id": INTS + ("4294967294", "4294967295"),
                "--create-node": None, "--real64-order": ("reference", "big-endian", "x"),
                "--glsl-version": ("330", "450", "100"), "--glsl-form": ("functions", "fragment", "compute",
                                                                         "points", "x"),
                "--glsl-label": ("color", "displacement", "x", ""), "--glsl-side": ("front", "back", "x"),
                "--interface-out": "out", "-m": ("m", "marble", "x", ""), "--scene": "in",
                "--input-format": ("auto", "mat", "json", "bytes", "vml", "x"),
                "--color": ("auto", "always", "never")},
    "lint": {"-f": ("text", "json", "sarif", "github", "x"), "--fail-on": ("error", "warning", "note", "never",
                                                                            "x"),
             "-o": "out", "--input-format": ("auto", "mat", "json", "bytes", "vml"), "--scene": "in",
             "--color": ("auto", "always", "never")},
    "import": {"-o": "out", "--bitmaps": "out", "--no-bitmaps": None,
               "--input-format": ("auto", "mat", "json", "bytes", "vml")},
    "fmt": {"--check": None, "--diff": None},
    "bake": {"-o": "out", "-m": ("m", "x"), "--label": ("color", "displacement", "x"),
             "--side": ("front", "back"), "--size": INTS, "--samples": INTS, "--precision": ("float32", "float64"),
             "--pixel-type": ("half", "float"), "--engine": ("numpy", "x", ""), "--scene": "in",
             "--layer": SPECS, "--bitmap": SPECS, "--light": SPECS, "--environment": SPECS, "--normal": SPECS,
             "--view": SPECS, "--alternative": ("a", "b"), "--time": FLOATS, "--shrink-constant": None,
             "-q": None},
    "preview": {"-o": "out", "--size": INTS + ("4x2",), "--samples": INTS, "--precision": ("float32", "float64"),
                "--cutaway": ("auto", "always", "never"), "--layer": SPECS, "--bitmap": SPECS,
                "--light": SPECS, "--environment": SPECS, "--time": FLOATS},
    "bench": {"--sizes": ("2", "2,3", "0", "-1", "", "100000", "x"), "--samples": ("1", "4", "0", "-4", "1,1000000"),
              "--precision": ("float32", "float64"), "--repeat": ("1", "0", "101"),
              "--memory": ("off", "inline", "separate"), "--quick": None, "--format": ("table", "json")},
}
#: Long names of the options above that the generator writes short.
LONG_NAMES = {"--output": "-o"}
#: Commands whose defaults would bake for long: always given a tiny size.
TINY = {"bake": ["--size", "2"], "preview": ["--size", "4", "--samples", "1"],
        "bench": ["--sizes", "2", "--samples", "1", "--memory", "off", "--precision", "float32"]}


def _may_write(out: str, opt: str) -> list:
    """What an output option may change: a new or regular file, a new folder's
    contents; a symlink's target (written through) but never the link; never
    a directory's contents for -o, nor a device node (written through, its
    inode unchanged)."""
    if out == "fixtures/link-out":
        return ["fixtures/target"]
    if opt == "--bitmaps":
        return {"bm": ["bm"], "fixtures/dir.mat": [out], "nodir/deeper": [out, "nodir"]}.get(out, [])
    if out in ("fixtures", ".", "fixtures/null-dev", "-", ""):
        return []
    return [out]


def gen_cli_case(rng: random.Random, index: int) -> Case:
    cmd = rng.choice(list(OPTIONS) + ["bogus", "", "--version", "--help", "-h"])
    argv = [cmd] if cmd else []
    outputs: list = []
    rare = rng.random() < 0.002
    paths = IN_PATHS + (RARE_PATHS if rare else ())
    if cmd in OPTIONS:
        argv += [rng.choice(paths) for _ in range(rng.choice((1, 1, 1, 2, 0)))]
        if cmd in TINY and rng.random() < 0.8:
            argv += TINY[cmd]
        for _ in range(rng.choice((0, 1, 2, 3, 5))):
            opt = rng.choice(list(OPTIONS[cmd]))
            vals = OPTIONS[cmd][opt]
            if vals is None:
                argv.append(opt)
                continue
            if vals == "out":
                v = rng.choice(OUT_DIRS if opt == "--bitmaps" else OUT_PATHS)
                outputs += _may_write(v, opt)
            elif vals == "in":
                v = rng.choice(paths + ("scene.json",))
            else:
                v = rng.choice(vals)
            argv += [opt, v] if rng.random() < 0.9 else [f"{opt}={v}" if opt.startswith("--") else opt + v]
        if rng.random() < 0.05:
            argv.append(rng.choice(("--bogus", "-Z", "--", "-", "--help", "--output")))
        if rng.random() < 0.1:
            rest = argv[1:]
            rng.shuffle(rest)
            argv[1:] = rest
        # an output option takes whatever follows it as its file ("-o --fail-on"),
        # after a shuffle or an appended option alike
        # (--output is -o's long name in every command that writes a file)
        outputs += [p for i, a in enumerate(argv[1:-1], 1) if OPTIONS[cmd].get(LONG_NAMES.get(a, a)) == "out"
                    for p in _may_write(argv[i + 1], LONG_NAMES.get(a, a))]
        if cmd in ("bake", "preview") and "-o" not in argv:
            argv += ["-o", "o.png"]
            outputs.append("o.png")
    # never an output over an input of the same run; but fmt rewrites its inputs in place
    inputs = {a for a in argv[1:] if not a.startswith("-")} - set(outputs)
    outputs = [o for o in outputs if o not in inputs or cmd == "fmt"]
    if cmd == "fmt" and "--check" not in argv and "--diff" not in argv:
        outputs += list(inputs)
    stdin = rs.GOOD_MAT.encode() if rng.random() < 0.5 else mutate_bytes(rng, rs.GOOD_MAT.encode())
    text_stdout = not ("bytes" in argv or ("-t" not in argv and cmd == "compile")) and cmd != "fmt"
    return Case("cli", index, argv, {}, stdin, tuple(o for o in outputs if o not in ("-", "")), text_stdout, None,
                allowance=work_allowance(argv))


#: Output a built-in lowered to ramps may add, per ramp point (GLSL, the largest
#: writer: 195 bytes a point measured on builtin #8314, cos() at --approx-error 1e-6).
BYTES_PER_RAMP_POINT = 256


def ramp_allowance(case: Case) -> int:
    """Bytes of output on top of the bound for the built-ins the case's files
    call: each may lower to matc's most ramp points (a fitted curve's size
    follows the error asked for, not the input's; past that budget it is
    E120), so 211 bytes of source may rightly compile to 137 KB of GLSL."""
    from matc.frontend.approximate import APPROXIMATED, MAX_POINTS_PER_CALL
    calls = sum(len(re.findall(rb"\b" + f.encode() + rb"\s*\(", data))
                for data in [*case.files.values(), case.stdin or b""] for f in APPROXIMATED)
    return calls * MAX_POINTS_PER_CALL * BYTES_PER_RAMP_POINT


#: The default --size of the commands that evaluate a material over pixels.
DEFAULT_PIXELS = {"bake": 1024 * 1024, "preview": 256 * 256}
SECONDS_PER_SAMPLE = 0.5e-6     # CPU time a pixel sample may take (a constant bakes at ~5 million a CPU second)
MAX_WORK_ALLOWANCE = 300.0


def work_allowance(argv: list) -> float:
    """CPU seconds on top of the bound for the work a command line asks for:
    pixels x samples of a bake or preview (``bake --samples 64`` at the
    default 1024x1024 is 67 million samples: slow, not hung).  0 for what
    is refused before any work (sizes and counts past matc's limits)."""
    if not argv or argv[0] not in DEFAULT_PIXELS:
        return 0.0
    values = {}
    for i, a in enumerate(argv):
        name, eq, v = a.partition("=")
        if name in ("--size", "--samples"):
            values[name] = v if eq else (argv[i + 1] if i + 1 < len(argv) else "")
    try:
        size = values.get("--size")
        w, _, h = (size or "").lower().partition("x")
        pixels = DEFAULT_PIXELS[argv[0]] if size is None else int(w) * int(h or w)
        samples = values.get("--samples", "auto")
        samples = 1 if samples == "auto" else int(samples)
    except ValueError:
        return 0.0
    from matc.limits import MAX_SAMPLES
    if not (0 < pixels <= 1 << 28 and 0 < samples <= MAX_SAMPLES):
        return 0.0
    return min(MAX_WORK_ALLOWANCE, pixels * samples * SECONDS_PER_SAMPLE)


GENERATORS = {"bytes": gen_bytes, "json": gen_json, "vml": gen_vml, "mat": gen_mat}
PROJECT_GENERATORS = {"config": fp.gen_config_case, "cache": fp.gen_cache_case, "builtin": fp.gen_builtin_case,
                      "fix": fp.gen_fix_case}


def make_case(reader: str, seed: int, index: int, seeds: Seeds) -> Case:
    rng = random.Random(f"{seed}:{reader}:{index}")
    if reader == "scene":
        return gen_scene_case(rng, index)
    if reader == "cli":
        return gen_cli_case(rng, index)
    if reader in PROJECT_GENERATORS:
        gen = PROJECT_GENERATORS[reader]
        return gen(rng, index, seeds) if reader == "fix" else gen(rng, index)
    data, ext = GENERATORS[reader](rng, seeds)
    return case_for_input(reader, index, rng, data, ext)

# --------------------------------------------------------------------------- the scratch directory


def make_fixtures(case_dir: Path) -> None:
    """The files command lines name, hostile kinds under fixtures/."""
    (case_dir / "good.mat").write_text(rs.GOOD_MAT)
    (case_dir / "scene.json").write_text(json.dumps(SCENE))
    (case_dir / "good.vml").write_text(_MINI_VML)
    fx = case_dir / "fixtures"
    fx.mkdir()
    (fx / "dir.mat").mkdir()
    (fx / "empty.mat").write_bytes(b"")
    (fx / "ctrl.mat").write_text(f"material m {{ output color(front: rgb(1, 1, 1)) }} {CONTROL}\n")
    from matc.limits import MAX_TEXT_BYTES
    rs.make_sparse(fx / "huge.mat", MAX_TEXT_BYTES + 1)
    with contextlib.suppress(OSError):
        os.symlink("/proc/self/environ", fx / "env-link.mat")
    (fx / "target").write_text("keep me\n")
    os.symlink("target", fx / "link-out")
    rs.make_fifo(fx / "fifo")
    rs.make_device(fx / "null-dev", "null")
    rs.make_device(fx / "zero-dev", "zero")
    rs.non_utf8_name(fx, b"bad\xff", ".mat")
    with contextlib.suppress(Exception):
        from matc.compiler import compile_paths, emit
        res = compile_paths([str(case_dir / "good.mat")])
        (case_dir / "good.json").write_bytes(emit(res.program, "json"))


def clear_dir(d: Path) -> None:
    """Empty ``d``, deepest entries first (shutil.rmtree recurses, and a case
    may be 1,100 folders deep)."""
    if not d.exists():
        return
    dirs, todo = [], [str(d)]
    while todo:
        top = todo.pop()
        with contextlib.suppress(OSError):
            for n in os.listdir(top):
                full = os.path.join(top, n)
                if os.path.isdir(full) and not os.path.islink(full):
                    dirs.append(full)
                    todo.append(full)
                else:
                    with contextlib.suppress(OSError):
                        os.unlink(full)
    for full in reversed(dirs):
        with contextlib.suppress(OSError):
            os.chmod(full, 0o700)
            os.rmdir(full)


def _output_bytes(case_dir: Path, outputs) -> int:
    n = 0
    for o in outputs:
        p = case_dir / o
        with contextlib.suppress(OSError, ValueError):
            if p.is_file() and not p.is_symlink():
                n += p.stat().st_size
    return n


def execute(case: Case, case_dir: Path) -> list:
    """Run one case in ``case_dir`` (cleared first); the promises it broke."""
    clear_dir(case_dir)
    stop = threading.Event()
    if case.reader == "cli":
        make_fixtures(case_dir)
        # a FIFO named on the command line is read as cat reads it, so it has a writer here
        threading.Thread(target=_serve_fifo, args=(case_dir / "fixtures" / "fifo", stop), daemon=True).start()
    for rel, data in case.files.items():
        _make_dirs(case_dir, rel.split("/")[:-1])
        (case_dir / rel).write_bytes(data)
    with _environment({k: str(case_dir / v) for k, v in case.env.items()}):
        for argv in case.warmup:
            rs.run_inprocess(argv, case.stdin)
        if case.cache_seed is not None:
            _mutate_cache(case, case_dir)
        before = rs.snapshot(case_dir)
        run = rs.run_inprocess(case.argv, case.stdin)
        after = rs.snapshot(case_dir)
        again = rs.run_inprocess(case.argv, case.stdin) if case.again and run.status in (0, 1) else None
        after_again = rs.snapshot(case_dir) if again else after
    stop.set()
    input_bytes = sum(len(d) for d in case.files.values()) + len(case.stdin) + sum(len(a) for a in case.argv)
    image_outputs = [o for o in case.outputs if o.endswith((".exr", ".png"))]
    # Only outputs the run wrote count: fmt may rewrite its inputs, but one it
    # refused (a 16 MiB sparse file) is not 16 MiB of output.
    written = {o for o in case.outputs if before.get(o) != after.get(o)} - set(image_outputs)
    found = rs.problems(run, input_bytes, _output_bytes(case_dir, written),
                        check_stdout_controls=case.text_stdout, allowance_bytes=ramp_allowance(case))
    served = ("fixtures/fifo",) if case.reader == "cli" else ()      # its writer moves its times
    changed = [c for c in rs.touched(before, after, case.outputs + served) if not _bitmap_image(c, case)]
    # an output folder (a build writes where its manifest says, inside the
    # project) allows new files in it, never a change to an input there
    changed += [f"changed input {f!r}" for f in case.files if f not in case.outputs
                and before.get(f) != after.get(f) and any(f.startswith(o.rstrip("/") + "/") for o in case.outputs)]
    if changed:
        found.append(("touched", "; ".join(changed)[:300]))
    if again is not None:
        found += [(k, "second run: " + d) for k, d in rs.problems(again, input_bytes, 0, check_stdout_controls=True)
                  if k != "unbounded"]
        moved = [c for c in rs.touched(after, after_again, ()) if not c.endswith("'cache'")]
        if moved:
            found.append(("unstable", "a second run changed " + "; ".join(moved)[:300]))
    name = rs.leaks(run, [SECRET] + _ENVIRONMENT)
    if name:
        found.append(("leak", f"the environment variable {name} is in the output"))
    return found


def _serve_fifo(path: Path, stop: threading.Event) -> None:
    """Write a good material into the FIFO ``path`` each time a reader opens
    it, until ``stop`` (never blocking: a case that does not read it ends)."""
    data = rs.GOOD_MAT.encode()
    while not stop.is_set():
        try:
            fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:                     # ENXIO: no reader yet (or the FIFO is gone)
            stop.wait(0.02)
            continue
        try:
            os.set_blocking(fd, True)
            os.write(fd, data)
        except OSError:
            pass
        finally:
            os.close(fd)
        stop.wait(0.1)


def _make_dirs(top: Path, parts: list) -> None:
    """mkdir -p, a folder at a time (pathlib's recursion fails 1,100 deep)."""
    d = str(top)
    for part in parts:
        d = os.path.join(d, part)
        if not os.path.isdir(d):
            os.mkdir(d)


@contextlib.contextmanager
def _environment(env: dict):
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _mutate_cache(case: Case, case_dir: Path) -> None:
    """Change each entry the warm-up wrote into the cache directory (and
    plant a pickle where matc might look for one)."""
    rng = random.Random(case.cache_seed)
    cache = case_dir / case.env["MATC_CACHE_DIR"]
    entries = sorted(p for p in cache.rglob("*") if p.is_file() and not p.is_symlink()) if cache.is_dir() else []
    for p in entries:
        if rng.random() < 0.8:
            p.write_bytes(fp.mutate_entry(rng, p.read_bytes()))
    if rng.random() < 0.2:
        cache.mkdir(parents=True, exist_ok=True)
        (cache / rng.choice(("matc-grammar.lark-cache", "grammar.lark-cache", "x.pickle"))).write_bytes(
            fp.pickle_payload())


def _bitmap_image(change: str, case: Case) -> bool:
    """import -o X.mat may write X.nID.exr beside it (or into --bitmaps DIR)."""
    name = change.split(" ", 1)[1].strip("'\"")
    if "import" in case.argv[:1] and re.search(r"\.n\d+\.exr$", name) and not name.startswith("fixtures/"):
        return True
    return "--bitmaps" in case.argv and any(name.startswith(a + "/") or name == a for a in case.outputs)

# --------------------------------------------------------------------------- the worker


def _limit_memory(gib: float) -> None:
    try:
        import resource
        n = int(gib * (1 << 30))
        resource.setrlimit(resource.RLIMIT_AS, (n, n))
    except (ImportError, ValueError, OSError):
        pass


_ENVIRONMENT: list = []


def worker(conn, reader: str, seed: int, start: int, stop: int, scratch: str, memory_gib: float,
           minimise: bool) -> None:
    os.environ[SECRET] = SECRET
    os.environ.pop("MATC_DEBUG", None)
    _limit_memory(memory_gib)
    _ENVIRONMENT[:] = rs.environment_lines()
    seeds = load_seeds()
    case_dir = Path(scratch) / f"case-{reader}"
    case_dir.mkdir(parents=True, exist_ok=True)
    os.chdir(case_dir)
    for i in range(start, stop):
        case = make_case(reader, seed, i, seeds)
        conn.send(("start", i, sum(len(d) for d in case.files.values()) + len(case.stdin or b""), case.allowance))
        try:
            found = execute(case, case_dir)
        except MemoryError:
            found = [("memory", "MemoryError in the harness")]
        small = None
        if found and minimise and case.primary:
            small = shrink(case, case_dir, found[0][0])
        conn.send(("done", i, found, small))
    conn.send(("end",))


def shrink(case: Case, case_dir: Path, kind: str, budget_s: float = 5.0, max_runs: int = 300) -> bytes | None:
    """A smaller primary input that still breaks the promise ``kind``
    (chunk deletion, halving the chunk each round), or None."""
    data = case.files[case.primary]
    deadline, runs = time.monotonic() + budget_s, 0
    chunk = max(1, len(data) // 2)
    while chunk >= 1 and time.monotonic() < deadline and runs < max_runs:
        i, progressed = 0, False
        while i < len(data) and time.monotonic() < deadline and runs < max_runs:
            trial = data[:i] + data[i + chunk:]
            files = dict(case.files, **{case.primary: trial})
            runs += 1
            if any(k == kind for k, _ in execute(Case(**{**case.__dict__, "files": files}), case_dir)):
                data, progressed = trial, True
            else:
                i += chunk
        if not progressed:
            chunk //= 2
    return data if len(data) < len(case.files[case.primary]) else None

# --------------------------------------------------------------------------- the driver


@dataclass
class Tally:
    cases: Counter = field(default_factory=Counter)              # reader -> cases run
    outcomes: Counter = field(default_factory=Counter)           # (reader, outcome) -> count
    failures: list = field(default_factory=list)                 # (reader, index, kind, detail)
    seconds: Counter = field(default_factory=Counter)

    def failed(self) -> int:
        return len(self.failures)


def _worker_context():
    """Workers forked from a fork server, a fresh process: a worker forked
    from the caller (pytest, after a test wrote an EXR in-process) inherits
    OpenEXR's thread pool without its threads, and its first EXR waits for
    them for ever.  Plain fork where there is no fork server."""
    try:
        return multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("fork")


def run_reader(reader: str, seed: int, count: int, budget: float | None, timeout: float, scratch: str,
               memory_gib: float, failures_dir: Path | None, tally: Tally, minimise: bool, start: int = 0) -> None:
    ctx = _worker_context()
    t0 = time.monotonic()
    i, stop = start, start + count
    seeds = None
    while i < stop and (budget is None or time.monotonic() - t0 < budget):
        parent, child = ctx.Pipe()
        p = ctx.Process(target=worker, args=(child, reader, seed, i, stop, scratch, memory_gib, minimise),
                        daemon=True)
        p.start()
        child.close()
        current, allowance, clock = None, timeout, None
        while True:
            left = None if budget is None else budget - (time.monotonic() - t0)
            if left is not None and left <= 0 and current is None:
                break
            if current is not None:
                late = _late(parent, p.pid, clock, allowance)
            else:
                late = None if parent.poll(max(timeout, 120)) else f"no answer in {max(timeout, 120)} s"
            if late:
                kind = "hang" if current is not None else "stall"
                _record(tally, reader, current if current is not None else i, [(kind, late)],
                        None, failures_dir, seed, seeds)
                p.kill()
                i = (current if current is not None else i) + 1
                break
            try:
                msg = parent.recv()
            except (EOFError, OSError):
                p.join(5)
                _record(tally, reader, current if current is not None else i,
                        [("crash", f"the worker died (exit status {p.exitcode})")], None, failures_dir, seed, seeds)
                i = (current if current is not None else i) + 1
                break
            if msg[0] == "start":
                current, allowance = msg[1], timeout + SECONDS_PER_MIB * msg[2] / (1 << 20) + msg[3]
                clock = (time.monotonic(), _cpu_seconds(p.pid))
            elif msg[0] == "done":
                _, idx, found, small = msg
                tally.cases[reader] += 1
                if found:
                    if seeds is None and failures_dir is not None:
                        seeds = load_seeds()
                    _record(tally, reader, idx, found, small, failures_dir, seed, seeds, counted=True)
                else:
                    tally.outcomes[(reader, "ok")] += 1
                current, i = None, idx + 1
            else:
                i = stop
                break
        p.kill()
        p.join(5)
        parent.close()
    tally.seconds[reader] += time.monotonic() - t0


def _cpu_seconds(pid: int):
    """CPU seconds used by process ``pid`` and its children, or None where
    that cannot be read (no psutil, the process gone)."""
    try:
        import psutil
        root = psutil.Process(pid)
        total = 0.0
        for proc in [root, *root.children(recursive=True)]:
            with contextlib.suppress(psutil.Error):
                t = proc.cpu_times()
                total += t.user + t.system + t.children_user + t.children_system
        return total
    except Exception:       # no psutil (ImportError), or psutil.Error: the process is gone
        return None


def _late(conn, pid: int, clock, allowance: float):
    """Wait for the worker's next message about its current case (started at
    ``clock``: (monotonic, CPU seconds)); None when one came, else why the case
    is hung: past ``allowance`` CPU seconds, or past WALL_FACTOR x that on the clock."""
    started, cpu0 = clock
    moved = (0.0, 0.0)          # (wall, CPU seconds) when the CPU time last moved
    while True:
        if conn.poll(0):        # an answer waiting is an answer, however late it is read
            return None
        wall = time.monotonic() - started
        cpu = _cpu_seconds(pid)
        used = wall if cpu is None or cpu0 is None else cpu - cpu0
        if used > allowance:
            return f"no answer after {used:.1f} CPU s (bound {allowance:.1f} s)" if cpu is not None \
                else f"no answer in {wall:.1f} s (bound {allowance:.1f} s)"
        if used > moved[1] + 0.01:
            moved = (wall, used)
        if wall > allowance and wall - moved[0] > STALL_SECONDS:
            return f"blocked: no answer in {wall:.1f} s on the clock, CPU time still at {used:.1f} s " \
                   f"for {wall - moved[0]:.1f} s (bound {allowance:.1f} s)"
        if wall > WALL_FACTOR * allowance:
            return f"no answer in {wall:.1f} s on the clock, {used:.1f} CPU s (bound {allowance:.1f} s)"
        if conn.poll(max(0.5, min(allowance - used, 1.0 if wall > allowance else allowance - wall))):
            return None


def _record(tally: Tally, reader, index, found, small, failures_dir, seed, seeds, counted=False) -> None:
    if not counted:
        tally.cases[reader] += 1
    for kind, detail in found:
        tally.outcomes[(reader, kind)] += 1
        tally.failures.append((reader, index, kind, detail))
    if failures_dir is None:
        return
    case = make_case(reader, seed, index, seeds or load_seeds())
    d = failures_dir / f"{reader}-{index}-{found[0][0]}"
    d.mkdir(parents=True, exist_ok=True)
    for rel, data in case.files.items():
        (d / _flat_name(rel)).write_bytes(data)
    if case.stdin:
        (d / "stdin").write_bytes(case.stdin)
    if small is not None:
        (d / f"min.{case.primary.rsplit('.', 1)[-1]}").write_bytes(small)
    (d / "case.json").write_text(json.dumps({"reader": reader, "index": index, "seed": seed,
                                             "argv": [os.fsencode(a).decode("utf-8", "backslashreplace")
                                                      for a in case.argv],
                                             "found": found,
                                             "replay": f"python bench/fuzz_all.py --seed {seed} --reader {reader} "
                                                       f"--case {index}"}, indent=1))


def _flat_name(rel: str) -> str:
    """A case file's path as one file name a file system takes (a path 1,100
    folders deep is shortened to its ends)."""
    flat = rel.replace("/", "_")
    return flat if len(flat) <= 120 else f"{flat[:50]}...{flat[-50:]}"


def signature(reader: str, kind: str, detail: str) -> tuple:
    """Failures that are probably one bug: same reader, kind and message shape."""
    if kind == "control":
        return reader, kind, detail.split(":", 1)[0]
    if kind in ("unbounded", "hang", "crash", "leak"):
        return reader, kind
    return reader, kind, re.sub(r"'[^']*'|\d+", "_", detail)[:60]


def report(tally: Tally, out=sys.stdout) -> None:
    kinds = sorted({k for _, k in tally.outcomes})
    kinds = ["ok"] + [k for k in kinds if k != "ok"]
    w = max([6] + [len(r) for r in tally.cases])
    print(f"{'reader':<{w}} {'cases':>8} " + " ".join(f"{k:>9}" for k in kinds) + "   seconds", file=out)
    for r in READERS:
        if r in tally.cases:
            print(f"{r:<{w}} {tally.cases[r]:>8} " + " ".join(f"{tally.outcomes[(r, k)]:>9}" for k in kinds)
                  + f"   {tally.seconds[r]:7.1f}", file=out)
    total = sum(tally.cases.values())
    print(f"{'total':<{w}} {total:>8} " + " ".join(f"{sum(n for (r, k), n in tally.outcomes.items() if k == kk):>9}"
                                                for kk in kinds), file=out)
    seen = Counter()
    for reader, index, kind, detail in tally.failures:
        sig = signature(reader, kind, detail)
        seen[sig] += 1
        if seen[sig] == 1:
            print(f"  {reader} #{index} {kind}: {detail[:200]}", file=out)
    repeats = sum(n - 1 for n in seen.values())
    if repeats:
        print(f"  (+{repeats} more failures with the same signature)", file=out)


def fuzz(readers=READERS, count: int = 600, seed: int = 1, budget: float | None = None, timeout: float = 10.0,
         memory_gib: float = 4.0, failures_dir=None, minimise: bool = False, start: int = 0,
         jobs: int = 1) -> Tally:
    """Run ``count`` cases (split evenly over ``readers``); the tally.  With
    ``jobs`` > 1, each reader's cases are cut into chunks that ``jobs``
    workers run side by side (each chunk in its own scratch folder)."""
    per = max(1, count // len(readers))
    size = per if jobs <= 1 else max(1, min(per, 500))
    chunks = [(r, s0, min(size, start + per - s0)) for r in readers for s0 in range(start, start + per, size)]
    share = None if budget is None else budget * max(1, jobs) / len(chunks)
    failures = Path(failures_dir) if failures_dir else None

    def run(chunk, scratch) -> Tally:
        r, s0, n = chunk
        part = Tally()
        d = Path(scratch) / f"{r}-{s0}"
        d.mkdir()
        run_reader(r, seed, n, share, timeout, str(d), memory_gib, failures, part, minimise, s0)
        # A line a chunk, as it ends: a long run stopped early still says what it covered.
        print(f"chunk {r} {s0}-{s0 + n - 1}: {part.cases[r]} cases, {len(part.failures)} failures, "
              f"{part.seconds[r]:.0f} s", file=sys.stderr, flush=True)
        return part

    tally = Tally()
    with tempfile.TemporaryDirectory(prefix="matc-fuzz-") as scratch:
        if jobs <= 1:
            parts = [run(c, scratch) for c in chunks]
        else:
            from concurrent.futures import ThreadPoolExecutor   # the threads only wait on their workers' pipes
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                parts = list(pool.map(lambda c: run(c, scratch), chunks))
        clear_dir(Path(scratch))
    for part in parts:
        tally.cases.update(part.cases)
        tally.outcomes.update(part.outcomes)
        tally.failures += part.failures
        tally.seconds.update(part.seconds)
    return tally


def replay(reader: str, seed: int, index: int) -> int:
    """Run one case here, verbosely: its command line, status and what it broke."""
    os.environ[SECRET] = SECRET
    _ENVIRONMENT[:] = rs.environment_lines()
    case = make_case(reader, seed, index, load_seeds())
    with tempfile.TemporaryDirectory(prefix="matc-fuzz-") as scratch:
        d = Path(scratch)
        cwd = os.getcwd()
        os.chdir(d)
        try:
            found = execute(case, d)
            with _environment({k: str(d / v) for k, v in case.env.items()}):
                run = rs.run_inprocess(case.argv, case.stdin)
        finally:
            os.chdir(cwd)
            clear_dir(d)
    print("argv:", case.argv)
    for rel, data in case.files.items():
        print(f"{rel}: {len(data)} bytes: {data[:300]!r}")
    print("status:", run.status, "escaped:", run.escaped)
    print("stderr:", run.err[:2000].decode("utf-8", "replace"))
    print("found:", found or "nothing")
    return 1 if found else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count", type=int, default=600, help="cases in all, split evenly over the readers")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--reader", action="append", choices=READERS, help="only this reader (repeatable)")
    ap.add_argument("--budget", type=float, help="seconds in all (split over the readers); stop when spent")
    ap.add_argument("--timeout", type=float, default=10.0, help="CPU seconds one case may take before it is a hang (plus 60 a MiB of input)")
    ap.add_argument("--memory-gib", type=float, default=4.0, help="RLIMIT_AS of the worker")
    ap.add_argument("--failures", help="write failing inputs here")
    ap.add_argument("--minimise", action="store_true", help="shrink each failing input (a few seconds each)")
    ap.add_argument("--start", type=int, default=0, help="first case index")
    ap.add_argument("--case", type=int, help="replay this one case of --reader, verbosely")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="cases run side by side (chunks of 500 a reader)")
    a = ap.parse_args(argv)
    readers = tuple(a.reader) if a.reader else READERS
    if a.case is not None:
        return replay(readers[0], a.seed, a.case)
    t0 = time.monotonic()
    tally = fuzz(readers, a.count, a.seed, a.budget, a.timeout, a.memory_gib, a.failures, a.minimise, a.start,
                 a.jobs)
    report(tally)
    print(f"{sum(tally.cases.values())} cases in {time.monotonic() - t0:.0f} s, seed {a.seed}: "
          f"{tally.failed()} failures")
    return 1 if tally.failed() else 0


if __name__ == "__main__":
    sys.exit(main())
