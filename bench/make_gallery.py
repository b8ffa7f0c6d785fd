"""Render the stdlib materials' previews and one texture set for the README gallery.

    python bench/make_gallery.py [--out docs/gallery] [--size 384] [--samples 9] [--no-readme]

One PNG per material of every file in matc/data/stdlib_materials/, named after it, and
a GIF for each animated one (matc-preview(1), THE GALLERY, says which
environment, bitmaps and times the previews use), and marble's texture set
(albedo, normal, height, color: matc-bake(1), TEXTURE SETS) in ``set/``,
baked under a key light; then the README's gallery table, between its two
gallery markers, is rewritten to show them with the first sentence of each
file's header comment.  Deterministic: running it again without changes to
matc or the stdlib rewrites the same bytes.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matc  # noqa: E402
from matc.diagnostics import MatcError  # noqa: E402
from matc.run.preview import render_gallery  # noqa: E402
from matc.report import format_text  # noqa: E402

STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
README = ROOT / "README.md"
START, END = "<!-- gallery: made by bench/make_gallery.py -->", "<!-- gallery end -->"
COLUMNS = 3


def sources() -> list[str]:
    return sorted(str(p) for p in STDLIB.glob("*.mat"))


def summary(path: str) -> str:
    """The first sentence of a file's header comment, without its "name.mat:"."""
    lines = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.startswith("#") or line.strip() == "#":
            break
        lines.append(line.lstrip("#").strip())
    text = re.sub(r"^\S+\.mat:\s*", "", " ".join(lines))
    m = re.match(r"(.+?[.!?])(\s|$)", text)
    return (m.group(1) if m else text).replace("|", "\\|")


def table(written: list[str], out: Path, captions: dict) -> str:
    """The gallery as a Markdown table, COLUMNS images across; an animated
    material's picture is its GIF."""
    names = [Path(w).stem for w in written if w.endswith(".png")]
    gifs = {Path(w).stem for w in written if w.endswith(".gif")}
    rel = out.resolve().relative_to(ROOT).as_posix()
    rows = ["| " + " | ".join([""] * COLUMNS) + " |", "|" + ":-:|" * COLUMNS]
    for i in range(0, len(names), COLUMNS):
        group = names[i:i + COLUMNS]
        pad = [""] * (COLUMNS - len(group))
        pics = [f"![{n}]({rel}/{n}.{'gif' if n in gifs else 'png'})" for n in group]
        text = [f"**{n}**: {captions.get(n, '')}".rstrip(": ") for n in group]
        rows.append("| " + " | ".join(pics + pad) + " |")
        rows.append("| " + " | ".join(text + pad) + " |")
    return "\n".join(rows) + "\n"


def rewrite_readme(block: str) -> bool:
    text = README.read_text(encoding="utf-8")
    a, b = text.find(START), text.find(END)
    if a < 0 or b < a:
        return False
    README.write_text(text[:a + len(START)] + "\n" + block + text[b:], encoding="utf-8")
    return True


SET_MATERIAL = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
SET_MAPS = ("albedo", "normal", "height", "color")
#: The set is lit from the upper left, warm, over a cool sky, so that its
#: color map shows what albedo leaves out.
SET_CONTEXT = matc.ContextOptions(lights=["directional:-1,1,1.2:1.0,0.85,0.7"],
                                  environment="sky:0.25,0.3,0.4:0.05,0.05,0.05")
#: Marble's veins are 2% of the plane deep: 4x makes their relief readable at 160 pixels.
SET_NORMAL_STRENGTH = 4.0
#: Four maps side by side: 256 pixels each keeps the row within a page.
SET_SIZE = 256


def render_set(out_dir: str, size: int, samples: int) -> list:
    """marble's texture set, ``set/marble_{map}.png`` under ``out_dir``."""
    target = Path(out_dir) / "set"
    target.mkdir(parents=True, exist_ok=True)
    res = matc.bake_set(str(SET_MATERIAL), str(target / "{material}_{map}.png"), maps=SET_MAPS,
                        settings=matc.BakeSettings(width=size, height=size, samples=samples, engine="numpy"),
                        map_options=matc.MapOptions(normal_strength=SET_NORMAL_STRENGTH), context=SET_CONTEXT)
    if not res.ok:
        raise MatcError(res.diagnostics)
    return [m.path for ts in res.sets for m in ts.maps]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"))
    ap.add_argument("--size", type=int, default=384)
    ap.add_argument("--samples", type=int, default=9)
    ap.add_argument("--no-readme", action="store_true", help="leave README.md alone")
    args = ap.parse_args(argv)
    srcs = sources()
    try:
        gallery = render_gallery(args.out, size=args.size, samples=args.samples, sources=srcs)
        written = gallery + render_set(args.out, SET_SIZE, args.samples)
    except MatcError as e:
        sys.stderr.write(format_text(list(e.diagnostics)))
        return 1
    for w in written:
        print(w)
    if not args.no_readme:
        from matc.compiler import compile_paths
        captions = {}
        for src in srcs:
            prog = compile_paths([src]).program
            for m in prog.materials if prog else ():
                captions[m.name] = summary(src)
        if not rewrite_readme(table(gallery, Path(args.out), captions)):
            sys.stderr.write(f"make_gallery: README.md has no {START} ... {END} block; not rewritten\n")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
