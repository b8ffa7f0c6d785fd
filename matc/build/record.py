"""The build record: one JSON file beside the outputs that says, for every
target (keyed by its output; a texture set's by its first file, its entry
listing them all), what made it (the settings, matc's version, the equivalent
``matc bake`` command) and the content hash of every file it read (its
source, every file that imports, bitmaps, the scene, environment images).

A target is up to date when its output exists, its record entry has the
same settings and matc version, the same import search (the configuration's
import-path, $MATC_PATH, the stdlib: ``resolution``), and every file the
entry lists still has the recorded hash (a missing file never does).
Imports are learnt while baking, as make learns them from a depfile: an edit
to an imported file, a new import, or a deleted one all change some recorded
hash.  So does a file that would now be found first for an import read from
the search path (a new ``common.mat`` beside the importer): where one could
appear is recorded as missing (``shadows``).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from matc.version import __version__
from matc.build.manifest import Target, in_root

FORMAT = 1
MISSING = "missing"


def file_hash(path: str, cache: Optional[dict] = None) -> str:
    """sha256 of a regular file's content, or MISSING (also for non-files)."""
    if cache is not None and path in cache:
        return cache[path]
    from matc.system.inputs import ReadError, read_file
    try:
        h = hashlib.sha256(read_file(path, 1 << 40)).hexdigest()
    except (ReadError, OSError, ValueError):
        h = MISSING
    if cache is not None:
        cache[path] = h
    return h


def settings_key(target: Target) -> str:
    """What, besides its inputs, decides a target's bytes."""
    blob = json.dumps({"matc": __version__, "settings": target.settings}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def bake_command(target: Target) -> str:
    """The ``matc bake`` command that writes the same file (for people)."""
    from matc.run.image_kinds import pixel_type_for
    o = dict(target.options)
    if target.is_set:           # -o the maps' pattern, as matc.build.run passes it
        pattern = target.pattern.replace("{", "{{").replace("}", "}}").replace("{{map}}", "{map}")
        parts = ["matc", "bake", target.source, "-o", pattern]
        for m, _ in target.set_maps:
            parts += ["--map", m]
        for kind, path in target.packages:
            parts += [f"--{kind}", path.replace("{", "{{").replace("}", "}}")]
        parts += ["--size", f"{target.width}x{target.height}"]
        first = target.set_maps[0][1] if target.set_maps else target.out
    else:
        parts = ["matc", "bake", target.source, "-o", target.out, "--label", target.map,
                 "--size", f"{target.width}x{target.height}"]
        first = target.out
    if target.material:
        parts += ["--material", target.material]
    flags = {"format": "--pixel-type"}      # the manifest's key -> matc bake's option
    o["format"] = pixel_type_for(first, o.get("format"))     # only where the file has one
    for name in ("samples", "precision", "format", "engine", "side", "scene", "environment", "time",
                 "alternative", "normal_strength", "normal_convention", "height_range"):
        if o.get(name) is not None:
            parts += [flags.get(name, "--" + name.replace("_", "-")), str(o[name])]
    for name, flag in (("layers", "--layer"), ("bitmaps", "--bitmap"), ("lights", "--light")):
        for v in o.get(name, ()):
            parts += [flag, v]
    for name in ("shrink_constant", "tileable"):
        if o.get(name):
            parts.append("--" + name.replace("_", "-"))
    return " ".join(_quote(p) for p in parts)


def _quote(s: str) -> str:
    import shlex
    return shlex.quote(s)


def resolution(source: str) -> dict:
    """Where ``source``'s imports are looked for after its own folder, and the
    configured approx-error: what decides its bytes besides its files."""
    from matc.diagnostics import MatcError
    from matc.frontend.loader import stdlib_dirs
    from matc.project.config import Configs
    try:
        settings = Configs().for_path(source)
    except MatcError:               # a broken configuration: the bake says why, and fails
        return {"config": "unreadable"}
    return {"search": [os.path.realpath(d) for d in stdlib_dirs(settings.import_path)],
            "approx_error": settings.approx_error}


def shadows(files, imports, search) -> list[str]:
    """Paths that do not exist but, created, would be found before an import
    that was read from a ``search`` directory: the same name beside a file
    that may import it (``files``, ``imports``), or in an earlier directory."""
    out: list[str] = []
    folders = sorted({os.path.dirname(os.path.realpath(f)) for f in (*files, *imports)})
    for real in imports:
        for i, d in enumerate(search):
            try:
                if os.path.commonpath([real, d]) != d:
                    continue
            except ValueError:
                continue
            name = os.path.relpath(real, d)
            for p in [os.path.join(f, name) for f in folders if f != d] + [os.path.join(e, name) for e in search[:i]]:
                if p != real and p not in out and not os.path.isfile(p):
                    out.append(p)
            break
    return out


@dataclass
class Record:
    path: str                       # the record file
    entries: dict                   # output (relative to the root) -> entry
    resolutions: dict = field(default_factory=dict)     # source -> resolution(source), this build's

    def resolution(self, target: Target, root: str) -> dict:
        src = in_root(root, target.source)
        if src not in self.resolutions:
            self.resolutions[src] = resolution(src)
        return self.resolutions[src]

    @classmethod
    def load(cls, path: str) -> "Record":
        """The record at ``path``; an absent one, or one that is not a record
        (not JSON, another format), is empty: every target stale.  It is read
        by the one bounded reader (matc.system.inputs.read_file, data-sized):
        a FIFO, a device or a huge file there is refused (E900) before the
        build waits on it or fills memory, not taken for an empty record."""
        from matc.diagnostics import MatcError, diag
        from matc.limits import MAX_DATA_BYTES
        from matc.system.inputs import ReadError, read_file
        try:
            data = json.loads(read_file(path, MAX_DATA_BYTES).decode("utf-8"))
            if data.get("format") == FORMAT and isinstance(data.get("outputs"), dict):
                return cls(path, data["outputs"])
        except ReadError as e:
            if os.path.exists(path):        # absent (a dangling link too): a first build
                raise MatcError([diag("E900", f"{e}; it is this build's record (remove it, and every target is "
                                              "remade)")]) from None
        except (ValueError, AttributeError):
            pass
        return cls(path, {})

    def stale(self, target: Target, root: str, hashes: dict) -> Optional[str]:
        """Why ``target`` must be remade, or None when it is up to date."""
        entry = self.entries.get(target.out)
        if entry is None:
            return "never built"
        for path in target.paths:
            if not os.path.isfile(in_root(root, path)):
                return "its output is missing" if path == target.out else f"its output {path} is missing"
        if entry.get("key") != settings_key(target):
            return "its settings or matc's version changed"
        if entry.get("resolution") != self.resolution(target, root):
            return "where its imports are found changed (import-path, MATC_PATH, approx-error)"
        for rel, h in sorted(entry.get("inputs", {}).items()):
            if file_hash(in_root(root, rel), hashes) != h:
                return f"{rel} changed" if h != MISSING else f"{rel} appeared"
        return None

    def update(self, target: Target, inputs: dict, root: str) -> None:
        """Remember that ``target`` was made from ``inputs`` (relative path -> hash)."""
        self.entries[target.out] = {"key": settings_key(target), "matc": __version__,
                                    "command": bake_command(target), "settings": target.settings,
                                    "resolution": self.resolution(target, root),
                                    "inputs": dict(sorted(inputs.items()))}
        if target.is_set:           # every file of the set, its key first
            self.entries[target.out]["outputs"] = list(target.paths)

    def forget(self, target: Target) -> None:
        self.entries.pop(target.out, None)

    def save(self) -> None:
        """Atomically: a build stopped at any moment leaves the old record or the new one."""
        from matc.system.atomic import write_atomic
        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        body = {"format": FORMAT, "matc": __version__, "outputs": dict(sorted(self.entries.items()))}
        # matc's own file: a link planted at its name is replaced, never written through
        write_atomic(self.path, (json.dumps(body, indent=1, sort_keys=True) + "\n").encode(), follow_links=False)
