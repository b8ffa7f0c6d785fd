"""The build manifest: ``[build]`` in matc.toml (or ``[tool.matc.build]`` in
pyproject.toml), expanded into targets.

    [build]
    out = "build/{material}_{map}.{ext}"    # the default output pattern
    [[build.target]]
    sources = ["materials/*.mat"]            # globs, relative to the manifest
    materials = ["*"]                        # names, or "*" for every one
    maps = ["color", "displacement"]         # output labels, or albedo, normal, height, reflection
    sizes = ["1024", "2048x1024"]
    formats = ["exr"]                        # exr, png, tif, tiff, tx or ktx2
    samples = 4                              # and every other matc bake option

Every product of sources x materials x maps x sizes x formats is a target
with its own output file.  With ``set = true``, a ``gltf``/``mtlx``
package pattern or an engine's ``preset``, the maps of one source x
material x size x format are one target instead: a texture set, every map
from one evaluation (matc bake --map, --preset), and its packages (matc
bake --gltf/--mtlx), written whole or not at all.  A map only a set defines (albedo, normal, height, reflection) is a
texture set of that one map.  Problems are diagnostics E930 with the
manifest's line and column where the TOML says where (a bad key, a bad
value)."""
from __future__ import annotations

import dataclasses
import glob
import itertools
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from matc.diagnostics import MatcError, Span, diag
from matc.display import display, display_path
from matc.limits import MAX_SAMPLES

#: option -> (type, default); the bake options a target may set.
OPTIONS = {
    "samples": (int, "auto"),            # or "auto", as for matc bake
    "precision": (str, "float32"),
    "format": (str, "half"),            # EXR pixel type
    "engine": (str, "auto"),
    "side": (str, "front"),
    "scene": (str, None),
    "layers": (list, []),
    "bitmaps": (list, []),
    "lights": (list, []),
    "environment": (str, None),
    "time": (float, None),
    "alternative": (str, None),
    "shrink_constant": (bool, False),
    "tileable": (bool, False),
    "normal_strength": (float, 1.0),    # texture-set maps (matc bake --normal-strength...)
    "normal_convention": (str, "opengl"),
    "height_range": (str, "normalized"),
    "preset": (str, None),              # an engine's texture set (matc bake --preset): implies set = true
}
AXES = ("sources", "materials", "maps", "sizes", "formats")
CHOICES = {"precision": ("float32", "float64"), "format": ("half", "float"), "side": ("front", "back"),
           "alternative": ("a", "b"), "normal_convention": ("opengl", "directx"),
           "height_range": ("normalized", "absolute")}


def preset_names() -> tuple:
    """The presets a target's 'preset' may name: matc.run.presets' table (imported when one names one)."""
    from matc.run.presets import PRESETS
    return tuple(PRESETS)


def set_maps() -> tuple:
    """The maps only a texture set makes: matc.run.maps.DEFINED_MAPS but
    color, which a target bakes as its label, byte for byte as before
    (imported when a manifest names maps: the planner brings numpy)."""
    from matc.run.maps import DEFINED_MAPS
    return tuple(m for m in DEFINED_MAPS if m != "color")


#: A target's package keys -> the file names each may have (matc bake --gltf, --mtlx).
PACKAGES = {"gltf": (".gltf", ".glb"), "mtlx": (".mtlx",)}
FIELDS = {"{stem}", "{material}", "{map}", "{size}", "{ext}", "{samples}", "{precision}", "{format}"}
DEFAULT_OUT = "build/{stem}/{material}_{map}_{size}.{ext}"
MAX_TARGETS = 100_000


@dataclass(frozen=True)
class Target:
    """One bake and everything that decides its bytes: a single output label
    to one file, or (``wanted``) a texture set, a file per map, and its
    packages.  A set's map files are ``pattern`` with {map} filled in
    (resolve_materials, which also adds the maps its packages are made of)."""
    out: str                    # path, relative to the manifest's folder (a set's: its first file)
    source: str                 # path, relative to the manifest's folder
    material: Optional[str]     # None: the source's only material
    map: str                    # the output label baked (a set's maps, joined by ",")
    width: int
    height: int
    options: tuple              # sorted (name, value) of OPTIONS, values JSON-able
    span: Optional[Span] = field(default=None, compare=False)   # its 'out' in the manifest
    wanted: tuple = ()          # a texture set: the maps asked for; () a single label
    pattern: str = ""           # a set's map files: 'out' with every field but {map} filled in
    set_maps: tuple = ()        # a set's ((map, path), ...) in the order baked, packages' maps included
    packages: tuple = ()        # ((kind, path), ...): "gltf" and "mtlx" packages of the set

    @property
    def is_set(self) -> bool:
        return bool(self.wanted or self.packages or dict(self.options).get("preset"))

    @property
    def paths(self) -> tuple:
        """Every file this target writes, its key (``out``) first."""
        if not self.is_set:
            return (self.out,)
        # (not made unique: two maps of a set on one file are refused, check_outputs)
        return (*(p for _, p in self.packages), *(p for _, p in self.set_maps))

    @property
    def settings(self) -> dict:
        """Everything but the inputs that decides the output (hashed into the record)."""
        got = {"source": self.source, "material": self.material, "map": self.map,
               "width": self.width, "height": self.height, **dict(self.options)}
        if self.is_set:         # (a single label's keys stay as they were: its record entries stay valid)
            got.update(maps=[[m, p] for m, p in self.set_maps], packages=[[k, p] for k, p in self.packages])
        return got

    def option(self, name):
        return dict(self.options).get(name, OPTIONS[name][1])

    def files(self) -> list[str]:
        """The inputs known before baking (imports are found while baking)."""
        o = dict(self.options)
        out = [self.source]
        if o.get("scene"):
            out.append(o["scene"])
        out += [spec.partition("=")[2] for spec in o.get("bitmaps", ()) if "=" in spec]
        env = o.get("environment") or ""
        if env.startswith("image:"):
            out.append(env[len("image:"):])
        return out


@dataclass(frozen=True)
class Manifest:
    path: str                   # the manifest file
    root: str                   # its folder: every path is relative to it
    targets: tuple = ()
    record: str = "build/.matc-build.json"
    materials_listed: dict = field(default_factory=dict)
    record_span: Optional[Span] = None


def in_root(root: str, path: str) -> str:
    """``path`` (relative to the manifest's folder ``root``) as a path to open:
    named as the manifest names it when the manifest is in the current directory."""
    if os.path.isabs(path) or root in ("", "."):
        return path
    return os.path.join(root, path)


def _inside(real: str, folder: str) -> bool:
    try:
        return os.path.commonpath([real, folder]) == folder
    except ValueError:              # another drive
        return False


def check_outputs(targets, root: str, record: str, record_span: Optional[Span] = None,
                  allow: tuple = (), manifest: Optional[str] = None) -> list:
    """E930 for every output, and the record, that lies outside the project
    (``root``, or an ``allow`` directory), links resolved; for one that is the
    manifest or a source; and for two that are one file (the same path, or
    one through a link)."""
    folders = [os.path.realpath(d) for d in (root or ".", *allow)]
    problems, seen = [], {}
    for path in sorted({t.source for t in targets}):
        seen[os.path.normcase(os.path.realpath(in_root(root, path)))] = ("the source", path)
    if manifest is not None:
        seen[os.path.normcase(os.path.realpath(manifest))] = ("the manifest", manifest)
    where = "the project directory" + (" and --allow-output-dir" if allow else "")
    for what, path, span in [("the record", record, record_span),
                             *((_describe(t, p), p, t.span) for t in targets for p in t.paths)]:
        real = os.path.realpath(in_root(root, path))
        if not any(_inside(real, f) for f in folders):
            problems.append(diag("E930", f"{what} would write {display_path(path)}, outside {where} "
                                         f"({display_path(folders[0])}); --allow-output-dir DIR allows DIR",
                                 span))
            continue
        key = os.path.normcase(real)
        if key in seen and seen[key][0] in ("the source", "the manifest"):
            problems.append(diag("E930", f"{what} would overwrite {seen[key][0]} {display_path(seen[key][1])}",
                                 span))
            continue
        if key in seen:
            other, other_path = seen[key]
            link = "" if os.path.normpath(other_path) == os.path.normpath(path) else \
                f", one through a link as {display_path(other_path)}"
            problems.append(diag("E930", f"two targets write {display_path(path)} ({other} and {what}{link}); "
                                         f"put {{material}}, {{map}}, {{size}} or {{ext}} in 'out'", span))
            continue
        seen[key] = (what, path)
    return problems


def _where(text: str, path: str, key: str, table_index: Optional[int]) -> Span:
    """The line:col of ``key`` in the manifest (the n-th [[build.target]] when given)."""
    lines = text.split("\n")
    start = 0
    if table_index is None:         # a key of [build] itself
        start = next((i for i, line in enumerate(lines)
                      if re.match(r"\s*\[\s*(tool\.matc\.)?build\s*\]", line)), 0)
    else:
        seen = -1
        for i, line in enumerate(lines):
            if re.match(r"\s*\[\[\s*(tool\.matc\.)?build\.target\s*\]\]", line):
                seen += 1
                if seen == table_index:
                    start = i
                    break
    for i in range(start, len(lines)):
        m = re.match(rf"\s*({re.escape(key)})\s*=", lines[i])
        if m:
            return Span(path, i + 1, m.start(1) + 1, i + 1, m.end(1) + 1)
    return Span(path, start + 1, 1, start + 1, 2)


def read_manifest(path: str) -> Manifest:
    """The manifest at ``path`` (matc.toml or pyproject.toml), its targets
    expanded (MatcError E930 on any problem, all of them at once)."""
    from matc.system.inputs import ReadError, read_file, without_bom
    try:
        data = without_bom(read_file(path, 4 << 20))
    except ReadError as e:
        raise MatcError([diag("E930", str(e))])
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise MatcError([diag("E930", f"{display_path(path)} is not UTF-8 text")])
    from matc.report import remember_source
    remember_source(path, text)         # for the carets under a manifest's problems
    table = _load_toml(text, path)
    if Path(path).name == "pyproject.toml":
        table = table.get("tool", {}).get("matc", {})
    build = table.get("build")
    if not isinstance(build, dict):
        raise MatcError([diag("E930", f"{display_path(path)} has no [build] table "
                                      f"(see matc-build(1) for an example)")])
    return expand(build, text, path)


def _load_toml(text: str, path: str) -> dict:
    try:
        import tomllib
    except ImportError:             # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        if m:
            line, col = int(m.group(1)), int(m.group(2))
        else:                       # "(at end of document)"
            lines = text.rstrip("\n").split("\n")
            line, col = len(lines), len(lines[-1]) + 1
        msg = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(e)) or "not TOML"
        raise MatcError([diag("E930", f"not valid TOML: {display(msg)}", Span(path, line, col, line, col + 1))])


def expand(build: dict, text: str, path: str) -> Manifest:
    root = str(Path(path).parent)
    problems: list = []

    def bad(msg, key, index=None):
        problems.append(diag("E930", msg, _where(text, path, key, index)))

    default_out = build.get("out", DEFAULT_OUT)
    problem = _out_problem(default_out)
    if problem:
        bad(problem, "out")
        default_out = None
    record = build.get("record", str(Path(_static_prefix(default_out or DEFAULT_OUT)) / ".matc-build.json"))
    if not isinstance(record, str) or not record or _control_char(record):
        bad(f"'record' holds the control character {_control_char(record)}; a path here may not"
            if isinstance(record, str) and _control_char(record) else "'record' must be a path", "record")
        record = ".matc-build.json"
    for key in build:
        if key not in ("out", "record", "target"):
            bad(f"unknown key '{display(key)}' in [build] (known: out, record, target)", key)
    specs = build.get("target", [])
    if isinstance(specs, dict):
        specs = [specs]
    if not isinstance(specs, list) or not specs:
        bad("[build] lists no [[build.target]]", "target")
        specs = []
    targets: list[Target] = []
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict):
            bad(f"target {i + 1} is not a table", "target")
            continue
        # Where its 'out' comes from: its own, [build]'s, or (the default) its table.
        out_span = _where(text, path, "out", i) if "out" in spec else \
            _where(text, path, "out", None) if "out" in build else _where(text, path, "[[", i)
        targets += _expand_one(spec, i, root, default_out, out_span, bad)
    if len(targets) > MAX_TARGETS:
        bad(f"the manifest expands to {len(targets):,} targets (at most {MAX_TARGETS:,})", "target")
    if problems:
        raise MatcError(problems)
    record_key = "record" if "record" in build else "out" if "out" in build else None
    return Manifest(path, root, tuple(targets), record,
                    record_span=_where(text, path, record_key, None) if record_key else None)


def _pattern_problem(out) -> Optional[str]:
    """Why ``out`` is not an output pattern, or None."""
    if not isinstance(out, str) or not out:
        return "'out' must be a path pattern"
    if _control_char(out):
        return f"'out' holds the control character {_control_char(out)}; a path here may not"
    unknown = set(re.findall(r"\{[^}]*\}", out)) - FIELDS
    if unknown:
        return f"'out' has unknown fields {', '.join(sorted(unknown))} (known: {', '.join(sorted(FIELDS))})"
    return None


def _out_problem(out) -> Optional[str]:
    """Why ``out`` is not a pattern of image files, or None."""
    from matc.run.image_kinds import KINDS
    problem = _pattern_problem(out)
    if problem is None and not out.endswith("{ext}") and os.path.splitext(out)[1].lower() not in KINDS:
        problem = f"'out' must end in .{{ext}} or one of {', '.join(KINDS)}: the extension says the image format"
    return problem


def _control_char(path: str) -> Optional[str]:
    """The first control character of ``path`` as U+XXXX, or None: a NUL cannot
    be in a file name at all, and an escape or a newline in an output name is a
    trap for every terminal and script that lists the folder."""
    hit = re.search(r"[\x00-\x1f\x7f-\x9f]", path)
    return f"U+{ord(hit.group()):04X}" if hit else None


def _describe(t: Target, path: Optional[str] = None) -> str:
    what = t.map
    if t.is_set:                # which file of the set
        what = next((f"{k} package" for k, p in t.packages if p == path), None) or \
            next((f"{m} map of a set" for m, p in t.set_maps if p == path), f"set of {t.map}")
    return f"{t.source}:{t.material or '*'} {what} {t.width}x{t.height}"


def _static_prefix(pattern: str) -> str:
    """The folder part of an output pattern before its first field."""
    head = pattern.split("{", 1)[0].replace("\\", "/")
    return head.rpartition("/")[0] or "."


def _strings(spec, key, default, bad, i) -> list:
    v = spec.get(key, default)
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(s, str) for s in v):
        bad(f"'{key}' must be a string or a non-empty list of strings", key, i)
        return []
    return v


def _size(text: str) -> Optional[tuple[int, int]]:
    m = re.fullmatch(r"\s*(\d{1,6})\s*(?:[xX]\s*(\d{1,6}))?\s*", text)
    if not m:
        return None
    w = int(m.group(1))
    return w, int(m.group(2) or w)


def _expand_one(spec: dict, i: int, root: str, default_out: Optional[str], out_span: Span, bad) -> list[Target]:
    known = set(AXES) | set(OPTIONS) | {"out", "set", *PACKAGES}
    for key in spec:
        if key not in known:
            bad(f"unknown key '{display(key)}' in target {i + 1} (known: {', '.join(sorted(known))})", key, i)
    sources = _sources(spec, i, root, bad)
    materials = _strings(spec, "materials", ["*"], bad, i)
    packages = _package_patterns(spec, bad, i)
    as_set = spec.get("set", False)
    if not isinstance(as_set, bool):
        bad("'set' must be true or false", "set", i)
    as_set = as_set is True or bool(packages) or "preset" in spec
    # a package or a preset alone bakes the maps it is made of (as matc bake --gltf or --preset without --map)
    maps = _strings(spec, "maps", ["color"], bad, i) if "maps" in spec or not (packages or "preset" in spec) \
        else []
    sizes = _sizes(spec, i, bad)
    formats = _formats(spec, i, packages, bad)
    options = _options(spec, i, bad)
    _check_preset(dict(options), spec, i, bad)
    out = spec.get("out", default_out)
    problem = _out_problem(out) if "out" in spec else None
    if problem:
        bad(problem, "out", i)
    if problem or out is None:      # (a bad [build] out is reported once, at its line)
        return []
    opts = tuple(sorted(options))
    if as_set and dict(opts).get("shrink_constant"):
        bad("'shrink_constant' writes a single map as 1x1; a texture set's maps keep their size", "shrink_constant",
            i)
        return []
    targets = []
    for src, mat, (w, h), fmt in itertools.product(sources, materials, sizes, formats):
        targets += _targets_of(out, src, mat, (w, h), fmt, opts, out_span, maps, packages, as_set)
    return targets


def _targets_of(out: str, src: str, mat: str, size: tuple, fmt: str, opts: tuple, out_span: Span, maps: list,
                packages: dict, as_set: bool) -> list[Target]:
    """The targets of one source, material, size and format: one set (its
    maps and packages), or one target per map."""
    w, h = size
    fields = {"stem": Path(src).stem, "material": mat if mat != "*" else "{material}", "map": "{map}",
              "size": f"{w}x{h}", "ext": fmt, "samples": str(dict(opts).get("samples", "auto")),
              "precision": dict(opts).get("precision", "float32"), "format": dict(opts).get("format", "half")}
    material = None if mat == "*" else mat
    if as_set:
        pattern = _filled(out, fields)
        return [Target(pattern.replace("{map}", (maps or ["albedo"])[0]), src, material, ",".join(maps),
                       w, h, opts, out_span, wanted=tuple(dict.fromkeys(maps)), pattern=pattern,
                       packages=tuple((k, _filled(p, fields)) for k, p in packages.items()))]
    targets = []
    only_sets = set_maps() if maps else ()
    for mp in maps:
        path = _filled(out, {**fields, "map": mp})
        if mp in only_sets:     # a map only a set makes: a set of one
            targets.append(Target(path, src, material, mp, w, h, opts, out_span, wanted=(mp,), pattern=path))
        else:
            targets.append(Target(path, src, material, mp, w, h, opts, out_span))
    return targets


def _sources(spec: dict, i: int, root: str, bad) -> list[str]:
    """The files the target's source patterns match, relative to ``root``, each once."""
    sources = []
    inside = os.path.realpath(root or ".")
    for pattern in _strings(spec, "sources", None, bad, i):
        found = sorted(glob.glob(os.path.join(glob.escape(root), pattern), recursive=True))
        found = [f for f in found if os.path.isfile(f)]
        # a manifest nobody reviewed must not make matc read (and echo, in its
        # diagnostics) files outside its project: links are followed to see
        outside = [f for f in found if not _within(os.path.realpath(f), inside)]
        if os.path.isabs(pattern) or outside:
            bad(f"'{display(pattern)}' reaches outside the project; a source must be a file inside it", "sources", i)
            continue
        if not found:
            bad(f"'{display(pattern)}' matches no file", "sources", i)
        found = [os.path.relpath(f, root) for f in found]
        sources += [f for f in found if f not in sources]
    return sources


def _within(path: str, folder: str) -> bool:
    try:
        return os.path.commonpath([os.path.normcase(path), os.path.normcase(folder)]) == os.path.normcase(folder)
    except ValueError:          # another drive (Windows)
        return False


def _sizes(spec: dict, i: int, bad) -> list[tuple[int, int]]:
    """(width, height) of each size the target asks for."""
    sizes = []
    for s in _strings(spec, "sizes", ["1024"], bad, i):
        wh = _size(s)
        if wh is None or not all(1 <= n <= 65536 for n in wh):
            bad(f"size '{display(s)}' is not W or WxH (1 to 65536)", "sizes", i)
        else:
            sizes.append(wh)
    return sizes


def _formats(spec: dict, i: int, packages: dict, bad) -> list[str]:
    """The file formats the target asks for (a glTF package's images are PNG)."""
    formats = _strings(spec, "formats", ["png"] if "gltf" in packages else ["exr"], bad, i)
    from matc.run.image_kinds import KINDS
    known = [ext[1:] for ext in KINDS]
    for f in formats:
        if f not in known:
            bad(f"format '{display(f)}' is not {', '.join(known[:-1])} or {known[-1]}", "formats", i)
        elif "gltf" in packages and f != "png":
            bad(f"format '{display(f)}': a glTF package's images are PNG (formats = [\"png\"])", "formats", i)
    return formats


def _options(spec: dict, i: int, bad) -> list[tuple]:
    """(name, value) of each bake option the target sets, each checked against its kind and choices."""
    options = []
    for name, (kind, _default) in OPTIONS.items():
        if name not in spec:
            continue
        v = spec[name]
        if name == "samples" and v == "auto":
            options.append((name, v))
            continue
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)) or \
                (kind is list and not all(isinstance(s, str) for s in v)):
            bad(f"'{name}' must be {'a list of strings' if kind is list else kind.__name__}"
                + (" or \"auto\"" if name == "samples" else ""), name, i)
            continue
        choices = CHOICES.get(name) or (preset_names() if name == "preset" else None)
        if choices and v not in choices:
            bad(f"'{name}' is '{display(str(v))}'; one of {', '.join(choices)}", name, i)
            continue
        if name == "samples" and not 1 <= v <= MAX_SAMPLES:
            bad(f"'samples' must be 1 to {MAX_SAMPLES}", name, i)
            continue
        options.append((name, tuple(v) if kind is list else v))
    return options


def _check_preset(options: dict, spec: dict, i: int, bad) -> None:
    """E930 for a 'normal_convention' that contradicts the preset's own (matc bake --preset's usage error)."""
    name = options.get("preset")
    if name is None or "normal_convention" not in options:
        return
    from matc.run.presets import PRESETS
    wanted = PRESETS[name].normal_convention
    if options["normal_convention"] != wanted:
        bad(f"'normal_convention' is '{options['normal_convention']}'; preset '{name}' writes {wanted} normal "
            f"maps", "normal_convention", i)


def _filled(pattern: str, fields: dict) -> str:
    for k, v in fields.items():
        pattern = pattern.replace("{" + k + "}", v)
    return pattern


def _package_patterns(spec: dict, bad, i) -> dict:
    """kind -> the package's file pattern, of a target's gltf and mtlx keys."""
    got = {}
    for kind, suffixes in PACKAGES.items():
        if kind not in spec:
            continue
        v = spec[kind]
        problem = _pattern_problem(v)
        if problem:
            bad(problem.replace("'out'", f"'{kind}'"), kind, i)
        elif "{map}" in v:
            bad(f"'{kind}': a package holds every map of its set; its name may not hold {{map}}", kind, i)
        elif not v.lower().endswith(suffixes):
            bad(f"'{kind}' must name a {' or '.join(suffixes)} file", kind, i)
        else:
            got[kind] = v
    return got


def source_materials(source: str) -> Optional[list]:
    """The materials of ``source`` (for a target with materials = ["*"], and
    what a package is made of); None when it cannot be read or has errors
    (baking it then says what they are)."""
    from matc.diagnostics import has_errors
    from matc.readers.dispatch import read_input
    got = read_input(source)
    return None if has_errors(got.diagnostics) and not got.materials else list(got.materials)


def _named(t: Target, name: str, material: Optional[str]) -> Target:
    """``t`` with {material} filled in, for one material of its source."""
    return dataclasses.replace(t, out=t.out.replace("{material}", name), material=material,
                               pattern=t.pattern.replace("{material}", name),
                               packages=tuple((k, p.replace("{material}", name)) for k, p in t.packages))


def _with_set_maps(t: Target, material, maps_of) -> Target:
    """A set target with its map files: the maps asked for, then its
    preset's, then those its packages are made of (``maps_of(wanted, kinds,
    material, side, preset)``), each named by the preset's {map} part where
    it has one."""
    kinds = [k for k, _ in t.packages]
    preset = t.option("preset")
    maps = list(maps_of(t.wanted, kinds, material, t.option("side"), preset)) if kinds or preset \
        else list(t.wanted)
    part = _file_part(preset)
    set_maps = tuple((m, t.pattern.replace("{map}", part(m))) for m in maps)
    out = t.packages[0][1] if t.packages else set_maps[0][1]
    return dataclasses.replace(t, out=out, map=",".join(maps), set_maps=set_maps)


def _file_part(preset: Optional[str]):
    """map -> the {map} part of its file's name: the preset's, else the map's name."""
    if preset is None:
        return lambda m: m
    from matc.run.presets import PRESETS
    return PRESETS[preset].file_part


def resolve_materials(manifest: Manifest, maps_of, materials=source_materials,
                      allow: tuple = ()) -> tuple[list[Target], list]:
    """Targets with "*" turned into one target per material of the source (a
    file of functions only has none); a source that cannot be read or has
    errors stays one target, which fails with its diagnostics.  A set's
    targets get their map files (``maps_of``: matc.build.run.set_maps).  The
    problems: outputs outside the project or that clash (check_outputs)."""
    out, problems = [], []
    cache: dict[str, Optional[list]] = {}
    for t in manifest.targets:
        src = in_root(manifest.root, t.source)
        if t.material is None or t.packages:
            if src not in cache:
                cache[src] = materials(src)
        mats = cache.get(src)
        if t.material is not None:
            named = [(t, next((m for m in mats or () if m.name == t.material), None))]
        elif mats is None:          # baking it reports why, under the source's name
            named = [(_named(t, Path(t.source).stem, None), None)]
        else:
            named = [(_named(t, m.name, m.name), m) for m in mats]
        out += [_with_set_maps(n, m, maps_of) if n.is_set else n for n, m in named]
    problems = check_outputs(out, manifest.root, manifest.record, manifest.record_span, allow, manifest.path)
    return out, problems
