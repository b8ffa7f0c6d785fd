"""The language server's answers, from an Index and the document's text:
hover, completion, definitions, references, rename, symbols, folding, colours.

Each function takes positions in matc's terms (1-based line, column in
characters) and returns lsprotocol values; matc.lsp.server converts the
protocol's positions (0-based, UTF-16) at the edge, with Lines.
"""
from __future__ import annotations

import bisect
import itertools
import os
import re
from pathlib import Path
from typing import Callable, Iterable, Optional

from lsprotocol import types as T
from pygls.uris import from_fs_path

from matc.frontend import ast as A
from matc.frontend.builtins import (BUILTINS, CANONICAL_WORDS, CONSTANT_NAMES, ENUM_WORDS, OUTPUT_PARAMS, REQUIRED,
                                    Builtin, Param)
from matc.frontend.loader import stdlib_dirs
from matc.ir.fragments import OUTPUT_LABELS, Geometry, Span, Texture, value_ranges
from matc.lsp.index import BINDING, FUNCTION, IMPORTED, MATERIAL, PARAMETER, Index, Symbol, contains
from matc.passes.lint import BITMAP_LAYERS, GEOMETRY_LAYERS
from matc.system.inputs import read_text



# --------------------------------------------------------------------------- positions

class Lines:
    """A text's lines, to convert matc columns (characters) to the protocol's
    (UTF-16 code units) and back."""

    def __init__(self, text: str):
        self.lines = text.split("\n")

    def text_of(self, line: int) -> str:
        return self.lines[line - 1] if 1 <= line <= len(self.lines) else ""

    def position(self, line: int, col: int) -> T.Position:
        line, units = self.place(line, col)
        return T.Position(line=line, character=units)

    def place(self, line: int, col: int) -> tuple[int, int]:
        """position() as (line, character), with no Position made (its
        validators; two for each finding published)."""
        s = self.text_of(line)[:max(col - 1, 0)]
        return max(line - 1, 0), len(s) if s.isascii() else len(s.encode("utf-16-le")) // 2

    def range(self, span: Span) -> T.Range:
        return T.Range(self.position(span.line, span.col), self.position(span.end_line, span.end_col))

    def column(self, pos: T.Position) -> tuple[int, int]:
        """The protocol position as matc's (line, col)."""
        s = self.text_of(pos.line + 1)
        if s.isascii():
            return pos.line + 1, min(pos.character, len(s)) + 1
        units = 0
        for i, ch in enumerate(s):
            if units >= pos.character:
                return pos.line + 1, i + 1
            units += 2 if ord(ch) > 0xFFFF else 1
        return pos.line + 1, len(s) + 1


_OTHER_FILES: dict[str, tuple[float, Lines]] = {}


def _lines_of(path: str, here: str, lines: Lines) -> Lines:
    """The lines of ``path``: the document's own, or another file's as it is on disk."""
    if path == here:
        return lines
    try:
        mtime = Path(path).stat().st_mtime
    except OSError:
        return Lines("")
    got = _OTHER_FILES.get(path)
    if got is None or got[0] != mtime:
        # through the one bounded reader (a FIFO or a device there is not waited on), its byte-order mark dropped
        text, _ = read_text(path)
        if text is None:
            return Lines("")
        got = _OTHER_FILES[path] = (mtime, Lines(text))
    return got[1]


def uri_of(path: str) -> str:
    return from_fs_path(str(Path(path).resolve())) or path


def location(span: Span, here: str, lines: Lines) -> T.Location:
    return T.Location(uri_of(span.file), _lines_of(span.file, here, lines).range(span))


# --------------------------------------------------------------------------- words

_KIND_WORDS = {"frag": "any expression (a fragment link)", "const": "a constant colour",
               "num": "a constant number", "str": "a string", "node": "a node id, or none",
               "bool": "true or false", "list16": "a list of 16 constant numbers, row-major",
               "hex": "a #rrggbb literal", "sig": "any expression; a constant one makes a cheaper fragment"}


def _ranges() -> dict:
    # The ranges the validator enforces (E208), in its words: declared with the fields, in the IR schema.
    return {name: r.words for name, r in value_ranges().items()}


def kind_words(p: Param) -> str:
    if p.kind.startswith("enum:"):
        return "one of " + ", ".join(ENUM_WORDS[p.kind[5:]])
    return _KIND_WORDS.get(p.kind, p.kind)


def _default_text(p: Param) -> Optional[str]:
    d = p.default
    if d is REQUIRED:
        return None
    if d is None:
        return "none"
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return d if p.kind.startswith("enum:") else f'"{d}"'
    if isinstance(d, tuple):
        return "rgb(" + ", ".join(f"{x:g}" for x in d) + ")"
    return f"{d:g}"


def signature(b: Builtin) -> str:
    parts = []
    for p in b.params:
        d = _default_text(p)
        parts.append(p.name if d is None else f"{p.name}: {d}")
    return f"{b.name}({', '.join(parts)})" + (" { position: colour ... }" if b.block else "")


def builtin_markdown(b: Builtin) -> str:
    ranges = _ranges()
    rows = ["| parameter | takes | default | range |", "|---|---|---|---|"]
    for p in b.params:
        name = p.name + (f" ({', '.join(p.aliases)})" if p.aliases else "")
        rows.append(f"| `{name}` | {kind_words(p)} | {_default_text(p) or 'required'} | "
                    f"{ranges.get(p.name, '')} |")
    body = "\n".join(rows) if b.params else "No parameters."
    return f"```matc\n{signature(b)}\n```\n{b.summary}\n\n{body}"


def _param_markdown(owner: str, p: Param) -> str:
    rng = _ranges().get(p.name)
    d = _default_text(p)
    return (f"`{p.name}`: parameter of `{owner}`: {kind_words(p)}" + (f"; default {d}" if d else "; required")
            + (f"; {rng}" if rng else ""))


# --------------------------------------------------------------------------- hover

def _source(span: Span, lines: Lines, limit: int = 200) -> str:
    if span.line == span.end_line:
        s = lines.text_of(span.line)[span.col - 1: span.end_col - 1]
    else:
        s = "\n".join([lines.text_of(span.line)[span.col - 1:]]
                      + [lines.text_of(n) for n in range(span.line + 1, span.end_line)]
                      + [lines.text_of(span.end_line)[:span.end_col - 1]])
    return s if len(s) <= limit else s[:limit] + " ..."


def _fmt_triple(v) -> str:
    if v[0] == v[1] == v[2] or (v[0] != v[0] and v[1] != v[1] and v[2] != v[2]):
        return repr(v[0])
    return "rgb(" + ", ".join(repr(x) for x in v) + ")"


def binding_facts(loaded, material: str, name: str, decl_span: Optional[Span] = None) -> list[str]:
    """What the lowered graph says of a binding: its folded value or proven
    range, the fragments it lowers to, the approximations in its expression
    (``decl_span``: where it is), the layers and bitmaps it reads."""
    from matc.passes.fold import known_constants
    from matc.ir.graph import reachable, successors
    m = next((m for m in getattr(loaded, "materials", ()) if m.name == material), None)
    b = m and next((b for b in m.bindings if b.name == name), None)
    if b is None or not isinstance(b.fragment, int) or b.fragment not in m.fragments or b.fragment in m.failed:
        return []           # (a failed expression's stand-in is no lowering of it: its errors say why)
    out = []
    value = known_constants(m).get(b.fragment)
    if value is not None:
        out.append(f"constant value: `{_fmt_triple(value)}`")
    else:
        from matc.passes.ranges import range_of
        r = range_of(m.fragments, b.fragment)
        out.append(f"proven range: `{r}` (every bake)" if r.bounded else "proven range: none (unbounded)")
    succ = successors(m)
    mine = reachable(succ, [b.fragment])
    out.append(lowers_to(m, b, mine, succ))
    fitted = [a for a in m.approximations if a.span is not None and decl_span is not None
              and a.span.file == decl_span.file and contains(decl_span, a.span.line, a.span.col)]
    if fitted:
        out.append("approximated: " + ", ".join(f"`{a.func}()` ≈ ±{a.error_text} ({a.ramps} ramp"
                                                f"{'s' * (a.ramps != 1)})" for a in fitted))
    layers, bitmaps = [], []
    for fid in sorted(mine):
        f = m.fragments.get(fid)
        if isinstance(f, (Geometry, Texture)):
            layers += [x for x in (f.layer_r, f.layer_g, f.layer_b) if isinstance(x, str) and x]
        if isinstance(f, Texture):
            bitmaps.append(f.bitmap)
    if layers:
        out.append("reads layers: " + ", ".join(f"`{x}`" for x in dict.fromkeys(layers)))
    if bitmaps:
        out.append("reads bitmaps: " + ", ".join(f"node {x}" for x in dict.fromkeys(bitmaps)))
    return out


def lowers_to(m, b, mine: set, succ: dict) -> str:
    """The fragments a binding's value is made of, by type, and how many of
    them are its own: not also part of another binding it uses."""
    from matc.ir.graph import reachable
    used = [c.fragment for c in m.bindings if c is not b and c.fragment in mine and c.fragment != b.fragment]
    own = len(mine - reachable(succ, used))
    kinds: dict = {}
    for fid in mine:
        kind = m.fragments[fid].TYPE.name.lower()
        kinds[kind] = kinds.get(kind, 0) + 1
    counts = ", ".join(f"{k} ×{n}" if n > 1 else k for k, n in sorted(kinds.items(), key=lambda kv: (-kv[1], kv[0])))
    n = len(mine)
    return (f"lowers to {n} fragment{'s' * (n != 1)}" + (f" ({own} of its own)" if own != n else "")
            + f": {counts}")


def hover(index: Index, lines: Lines, line: int, col: int, loaded=None, diagnostics=()) -> Optional[T.Hover]:
    """What the cursor is on and, where a finding is, the finding and what it
    suggests was meant (an error's location has no symbol to describe)."""
    occ = index.at(line, col)
    text = _hover_text(index, lines, occ, loaded) if occ is not None else None
    here = [d for d in diagnostics if d.span is not None and d.span.file == index.path
            and contains(d.span, line, col)]
    findings = [_finding_markdown(index, d) for d in here]
    if text is None and not findings:
        return None
    span = occ.span if occ is not None else here[0].span
    return T.Hover(T.MarkupContent(T.MarkupKind.Markdown, "\n\n---\n\n".join([*findings, *([text] if text else [])])),
                   lines.range(span))


def _finding_markdown(index: Index, d) -> str:
    out = f"**{d.code}** {d.message}"
    meant = d.replacement.text if d.replacement is not None else None
    if meant is None:
        return out
    b = BUILTINS.get(meant)
    call = next((c for c in reversed(index.calls) if contains(c.span, d.span.line, d.span.col)), None)
    owner = BUILTINS.get(call.func) if call is not None else None
    p = owner and next((p for p in owner.params if meant in (p.name, *p.aliases)), None)
    what = (builtin_markdown(b) if b else _param_markdown(owner.name + "()", p) if p
            else _word_text(meant) or f"`{meant}`")
    return f"{out}\n\nmeant: {what}"


def _hover_text(index, lines, occ, loaded) -> Optional[str]:
    node, sym = occ.node, occ.symbol
    if isinstance(node, A.ImportDecl):
        target = dict((id(d), t) for d, t in index.imports).get(id(node))
        return f"import of `{target}`" if target else f'"{node.path}" cannot be found'
    if isinstance(node, A.Arg):                 # a keyword argument's name
        call = next((c for c in index.calls if node in c.args), None)
        b = BUILTINS.get(call.func) if call else None
        p = b and next((p for p in b.params if node.keyword in (p.name, *p.aliases)), None)
        if p is not None:
            return _param_markdown(b.name + "()", p)
        if call is not None and call.func in index.functions:
            return f"argument `{node.keyword}` of `{call.func}`"
        return None
    if isinstance(node, A.OutputDecl):
        known = "" if node.label in OUTPUT_LABELS else f" (renderers know {', '.join(OUTPUT_LABELS)})"
        return (f"output `{node.label}`{known}: what surfaces show, on the front and back sides\n\n"
                + "\n".join(f"- {_param_markdown('output', p)}" for p in OUTPUT_PARAMS))
    if isinstance(node, A.Call) and sym is None:
        b = BUILTINS.get(node.func)
        return builtin_markdown(b) if b else f"`{node.func}` is neither a fragment nor a function"
    if sym is None:
        return _word_text(occ.name)
    if sym.kind == FUNCTION:
        fn = sym.decl
        where = "" if fn.span.file == index.path else f"\n\nfrom `{fn.span.file}`"
        body = _source(fn.span, _lines_of(fn.span.file, index.path, lines))
        return f"```matc\nfn {body}\n```\nfunction, expands inline{where}"
    if sym.kind == PARAMETER:
        return f"parameter `{sym.name}` of function `{sym.decl.name}`"
    if sym.kind == BINDING:
        facts = binding_facts(loaded, sym.scope.name, sym.name, sym.decl.span) if loaded is not None else []
        return "\n\n".join([f"```matc\n{_source(sym.decl.span, lines)}\n```",
                            f"binding in material `{sym.scope.name}`", *facts])
    if sym.kind == MATERIAL:
        m = sym.decl
        outs = [o.label for o in m.members if isinstance(o, A.OutputDecl)]
        n = sum(isinstance(o, A.Binding) for o in m.members)
        return f"material `{m.name}`: {n} binding{'s' if n != 1 else ''}, outputs: {', '.join(outs) or 'none'}"
    return None


def _word_text(word: str) -> Optional[str]:
    if word in CONSTANT_NAMES:
        return f"`{word}`: the constant {CONSTANT_NAMES[word]!r} (all three channels)"
    kinds = [k for k, words in ENUM_WORDS.items() if word in words]
    if kinds:
        k = kinds[0]
        return (f"`{word}`: {k.replace('_', ' ')} value {int(ENUM_WORDS[k][word])} "
                f"(`{CANONICAL_WORDS[k][ENUM_WORDS[k][word]]}`)")
    if word in ("true", "false", "none"):
        return f"`{word}`"
    return None


# --------------------------------------------------------------------------- definition, references, rename

def definition(index: Index, lines: Lines, line: int, col: int) -> Optional[list[T.Location]]:
    occ = index.at(line, col)
    if occ is None:
        return None
    if isinstance(occ.node, A.ImportDecl):
        target = dict((id(d), t) for d, t in index.imports).get(id(occ.node))
        if target is None:
            return None
        return [T.Location(uri_of(str(target)), T.Range(T.Position(0, 0), T.Position(0, 0)))]
    if occ.symbol is None:
        return None
    return [location(occ.symbol.span, index.path, lines)]


def references(index: Index, lines: Lines, line: int, col: int, declaration: bool,
               workspace: Callable[[], Iterable[tuple[str, str]]] = lambda: ()) -> Optional[list[T.Location]]:
    """Every place that names the symbol at the cursor; for a function, in
    every file of ``workspace()`` (as for rename) that uses it too, and in
    the file that defines it."""
    from matc.lsp.workspace import uses_elsewhere
    occ = index.at(line, col)
    if occ is None or occ.symbol is None:
        return None
    sym = occ.symbol
    out = [location(o.span, index.path, lines) for o in index.references(sym)
           if declaration or o.span != sym.span]
    if sym.kind != FUNCTION:
        return out
    home = os.path.realpath(sym.span.file)
    for path, text, _, spans in uses_elsewhere(sym, index, itertools.chain(workspace(), from_disk([sym.span.file]))):
        there, same = Lines(text), os.path.realpath(path) == home
        out += [T.Location(uri_of(path), there.range(s)) for s in spans
                if declaration or not (same and (s.line, s.col) == (sym.span.line, sym.span.col))]
    return out


def _in_stdlib(path: str) -> bool:
    from matc.frontend.loader import bundled_stdlib
    std = bundled_stdlib()
    if std is None:
        return False
    real, root = os.path.realpath(path), os.path.realpath(std)
    return os.path.commonpath([real, root]) == root


def from_disk(paths) -> Iterable[tuple[str, str]]:
    """(path, text) of each readable .mat file of ``paths``."""
    from matc.system.inputs import ReadError, read_file
    for path in paths:
        try:
            yield path, read_file(path, 16 << 20).decode("utf-8-sig")
        except (ReadError, OSError, ValueError):
            continue


def project_files(roots, limit: int = 5000) -> Iterable[str]:
    """The .mat files under the workspace ``roots`` (hidden folders skipped,
    symlinked folders not followed), at most ``limit``."""
    n = 0
    for root in roots:
        for d, dirs, files in os.walk(root):
            dirs[:] = sorted(x for x in dirs if not x.startswith(".") and x not in ("node_modules", "__pycache__"))
            for name in sorted(files):
                if name.endswith(".mat") and not name.startswith("."):
                    n += 1
                    if n > limit:
                        return
                    yield os.path.join(d, name)


def rename_target(index: Index, line: int, col: int) -> Optional[Symbol]:
    """The symbol a rename at the cursor renames: a binding or parameter of
    this file, or a function of this file or of a project file it imports
    (the stdlib is not the project's to rename)."""
    occ = index.at(line, col)
    sym = occ.symbol if occ else None
    if sym is None or sym.kind not in (BINDING, PARAMETER, FUNCTION):
        return None
    if sym.span.file != index.path and (sym.kind != FUNCTION or _in_stdlib(sym.span.file)):
        return None
    return sym


def rename(index: Index, lines: Lines, uri: str, line: int, col: int, new: str,
           workspace: Callable[[], Iterable[tuple[str, str]]] = lambda: ()) -> Optional[T.WorkspaceEdit]:
    """The edits of a rename.  A function is renamed in every file that
    defines or uses it: this one, and the (path, text) pairs ``workspace()``
    gives (the open documents, then the project's other .mat files); a new
    name that is no name or already means something there is refused
    (ValueError, matc.lsp.workspace.check_new_name)."""
    from matc.lsp.workspace import check_new_name, uses_elsewhere
    sym = rename_target(index, line, col)
    if sym is None:
        return None
    if sym.kind != FUNCTION:
        check_new_name(sym, index, new)
        return T.WorkspaceEdit(changes={uri: [T.TextEdit(lines.range(o.span), new) for o in index.references(sym)]})
    check_new_name(sym, index, new)         # before any other file is read
    elsewhere = list(uses_elsewhere(sym, index, itertools.chain(workspace(), from_disk([sym.span.file]))))
    check_new_name(sym, index, new, [other for _, _, other, _ in elsewhere])
    changes = {uri: [T.TextEdit(lines.range(o.span), new) for o in index.references(sym)]}
    for path, text, _, spans in elsewhere:
        there = Lines(text)
        changes[uri_of(path)] = [T.TextEdit(there.range(s), new) for s in spans]
    return T.WorkspaceEdit(changes=changes)


# --------------------------------------------------------------------------- symbols, folding

def document_symbols(index: Index, lines: Lines) -> list[T.DocumentSymbol]:
    out = []
    for item in index.module.items if index.module else ():
        r = lines.range(item.span)
        if isinstance(item, A.ImportDecl):
            out.append(T.DocumentSymbol(item.path, T.SymbolKind.Module, r, r, detail="import"))
        elif isinstance(item, A.FnDecl):
            sel = lines.range(item.name_span)
            out.append(T.DocumentSymbol(item.name, T.SymbolKind.Function, r, sel,
                                        detail=f"fn {item.name}({', '.join(n for n, _ in item.params)})"))
        elif isinstance(item, A.MaterialDecl):
            kids = []
            for m in item.members:
                if isinstance(m, A.Binding):
                    kids.append(T.DocumentSymbol(m.name, T.SymbolKind.Variable, lines.range(m.span),
                                                 lines.range(m.name_span), detail="binding"))
                else:
                    kids.append(T.DocumentSymbol(m.label, T.SymbolKind.Event, lines.range(m.span),
                                                 lines.range(m.label_span), detail="output"))
            out.append(T.DocumentSymbol(item.name, T.SymbolKind.Class, r, lines.range(item.name_span),
                                        detail="material", children=kids))
    return out


def folding_ranges(index: Index) -> list[T.FoldingRange]:
    out = []
    module = index.module
    if module is None:
        return out
    spans = [i.span for i in module.items if not isinstance(i, A.ImportDecl)]
    spans += [c.span for c in index.calls]
    for s in sorted(set((s.line, s.end_line) for s in spans)):
        if s[1] > s[0]:
            out.append(T.FoldingRange(start_line=s[0] - 1, end_line=s[1] - 1))
    run: list[int] = []
    for c in module.comments + [None]:
        if c is not None and run and c.span.line == run[-1] + 1:
            run.append(c.span.line)
            continue
        if len(run) > 1:
            out.append(T.FoldingRange(start_line=run[0] - 1, end_line=run[-1] - 1,
                                      kind=T.FoldingRangeKind.Comment))
        run = [c.span.line] if c is not None else []
    return out


# --------------------------------------------------------------------------- colours

# Strings, then hex colours (which beat comments, as in matc/data/grammar/matc.lark),
# then comments: only the middle ones are colours.
_HEX_TOKENS = re.compile(r'"(?:[^"\\\n]|\\["\\])*"|#([0-9a-fA-F]{6})(?![0-9a-zA-Z_])|#[^\n]*')
_LINEAR_BEFORE = re.compile(r"\blinear\s*\(\s*$")


def document_colors(text: str) -> list[T.ColorInformation]:
    """A swatch for each #rrggbb literal, in sRGB as editors show colours: the
    digits themselves, and for linear(#rrggbb) the digits' linear values encoded."""
    from matc.srgb import hex_as_linear, srgb_encode
    lines = Lines(text)
    out = []
    for m in _HEX_TOKENS.finditer(text):
        if m.group(1) is None:
            continue
        digits = m.group(1)
        line_start = text.rfind("\n", 0, m.start()) + 1
        if _LINEAR_BEFORE.search(text, line_start, m.start()):
            rgb = tuple(float(c) for c in srgb_encode(hex_as_linear(digits)))
        else:
            rgb = tuple(int(digits[i:i + 2], 16) / 255 for i in (0, 2, 4))
        line = text.count("\n", 0, m.start()) + 1
        col = m.start() - line_start + 1
        rng = T.Range(lines.position(line, col), lines.position(line, col + 7))
        out.append(T.ColorInformation(rng, T.Color(*rgb, alpha=1.0)))
    return out


def color_presentations(text: str, rng: T.Range, color: T.Color) -> list[T.ColorPresentation]:
    """The literal for a colour picked (sRGB) over the swatch at ``rng``: #rrggbb,
    or inside linear(...) the digits of its linear value."""
    from matc.srgb import srgb_decode
    lines = Lines(text)
    line, col = lines.column(rng.start)
    rgb = [min(1.0, max(0.0, c)) for c in (color.red, color.green, color.blue)]
    if _LINEAR_BEFORE.search(lines.text_of(line)[:col - 1]):
        ks = [round(srgb_decode(c) * 255) for c in rgb]
    else:
        ks = [round(c * 255) for c in rgb]
    literal = "#" + "".join(f"{k:02x}" for k in ks)
    return [T.ColorPresentation(label=literal, text_edit=T.TextEdit(rng, literal))]


# --------------------------------------------------------------------------- completion

def _call_context(text: str, offset: int):
    """(name of the call the cursor is in, 'output' when it is an output,
    index of the argument, keyword of that argument, inside a string, offset
    of the call's parenthesis) from the text alone: a file being typed need
    not parse."""
    line_start = text.rfind("\n", 0, offset) + 1
    in_string = _in_string(text[line_start:offset])
    depth, commas, i = 0, 0, offset - 1
    lo = max(0, offset - 20000)
    arg_start = offset
    while i >= lo:
        ch = text[i]
        if ch in ")]}":
            depth += 1
        elif ch in "([{":
            if depth == 0:
                if ch != "(":
                    return None, False, 0, None, in_string, -1
                m = re.search(r"([A-Za-z_][A-Za-z0-9_]*)\s*\Z", text[max(lo, i - 100):i])
                if m is None:
                    return None, False, 0, None, in_string, -1
                before = text[max(lo, i - 100 - 10):i - len(m.group(0))]
                is_output = bool(re.search(r"\boutput\s*\Z", before))
                kw = re.match(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*:", text[arg_start:offset])
                return m.group(1), is_output, commas, kw.group(1) if kw else None, in_string, i
            depth -= 1
        elif ch == "," and depth == 0:
            if commas == 0:
                arg_start = i + 1
            commas += 1
        i -= 1
    return None, False, 0, None, in_string, -1


_KEYWORD_ARG = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*:")


def _arguments(text: str, paren: int, offset: int) -> list[tuple[str, bool]]:
    """The call's arguments (text, whether the cursor is in it), up to its
    closing parenthesis or the end of the line it is typed on."""
    args, depth, start, i, end = [], 0, paren + 1, paren + 1, min(len(text), paren + 20000)
    while i < end:
        ch = text[i]
        if ch == '"':
            close = text.find('"', i + 1, end)
            i = end if close < 0 else close + 1
            continue
        if ch in "([{":
            depth += 1
        elif ch in ")]}" or (ch == "," and depth == 0):
            if depth == 0:
                args.append((text[start:i], start <= offset <= i))
                if ch != ",":
                    return args
                start = i + 1
            else:
                depth -= 1
        elif ch == "\n" and i >= offset and not text[start:i].strip():
            break               # the call is not closed yet: what follows is not in it
        i += 1
    args.append((text[start:i], start <= offset <= i))
    return args


def _given(params, text: str, paren: int, offset: int) -> set:
    """The names of the parameters the call already has, by keyword (or an
    alias) or by position, the argument at the cursor left out."""
    given, position = set(), 0
    for arg, here in _arguments(text, paren, offset):
        kw = _KEYWORD_ARG.match(arg)
        if kw:
            given |= {p.name for p in params if kw.group(1) in (p.name, *p.aliases)}
        elif not here and arg.strip() and position < len(params):
            given.add(params[position].name)
        position += not kw
    return given


def _in_string(before: str) -> bool:
    quotes, i = 0, 0
    while i < len(before):
        ch = before[i]
        if ch == "\\" and quotes % 2:
            i += 2
            continue
        if ch == '"':
            quotes += 1
        elif ch == "#" and quotes % 2 == 0 and not re.match(r"#[0-9a-fA-F]{6}", before[i:]):
            return False
        i += 1
    return quotes % 2 == 1


def _item(label, kind, detail=None, doc=None, sort="5", insert=None, edits=None) -> T.CompletionItem:
    return T.CompletionItem(label=label, kind=kind, detail=detail, sort_text=f"{sort}{label}",
                            documentation=T.MarkupContent(T.MarkupKind.Markdown, doc) if doc else None,
                            insert_text=insert, additional_text_edits=edits)


def stdlib_functions() -> list[tuple[str, A.FnDecl]]:
    """(file name, function) for every function of the stdlib directories."""
    out = []
    for d in stdlib_dirs():
        for p in sorted(d.glob("*.mat")):
            mod = IMPORTED.module(p)
            for item in mod.items if mod else ():
                if isinstance(item, A.FnDecl):
                    out.append((p.name, item))
    return out


_BOUND = re.compile(r"^[ \t]*([A-Za-z_][A-Za-z0-9_]*)[ \t]*=", re.M)
_TOP = re.compile(r"^(?:material|fn|import)\b", re.M)


def focus(text: str, offset: int) -> Optional[str]:
    """The text with every material but the one at ``offset`` blanked out
    (its lines left empty, so that positions stay where they are), or None
    when ``offset`` is in no material.  A material depends only on the
    functions and imports of its file, so what a hover says of a place in
    it is the same in this text, which is parsed and lowered in a fraction
    of the time the whole file takes."""
    starts = [m.start() for m in _TOP.finditer(text)]
    i = bisect.bisect_right(starts, offset) - 1
    if i < 0 or not text.startswith("material", starts[i]):
        return None
    out = ["\n" * text.count("\n", 0, starts[0] if starts else len(text))]
    for k, a in enumerate(starts):
        b = starts[k + 1] if k + 1 < len(starts) else len(text)
        keep = k == i or not text.startswith("material", a)
        out.append(text[a:b] if keep else "\n" * text.count("\n", a, b))
    return "".join(out)


def _typed_bindings(text: str, scope: A.MaterialDecl) -> list[str]:
    """Names bound in the material's text, read line by line: a material being
    typed may have lost bindings to the parser's recovery."""
    from matc.project.fixes import line_starts, offset
    a = offset(line_starts(text), text, scope.span.line, 1)
    top = _TOP.search(text, a + 1)
    return _BOUND.findall(text, a, top.start() if top else len(text))


def completion(index: Index, text: str, offset: int, line: int, col: int) -> list[T.CompletionItem]:
    func, is_output, arg_i, keyword, in_string, paren = _call_context(text, offset)
    if in_string:
        return _string_items(text, offset, func, arg_i, keyword)
    items: list[T.CompletionItem] = []
    params = OUTPUT_PARAMS if is_output else (BUILTINS[func].params if func in BUILTINS else None)
    if params is None and func in index.functions:
        params = tuple(Param(n, "frag") for n, _ in index.functions[func].decl.params)
    if params is not None and keyword is None:
        given = _given(params, text, paren, offset)
        for p in params:
            if p.name not in given:
                items.append(_item(f"{p.name}:", T.CompletionItemKind.Property, kind_words(p),
                                   sort="1", insert=f"{p.name}: "))
        p = params[arg_i] if arg_i < len(params) else None
    else:
        p = next((p for p in params or () if keyword in (p.name, *p.aliases)), None)
    if p is not None and p.kind.startswith("enum:"):
        for w in ENUM_WORDS[p.kind[5:]]:
            items.append(_item(w, T.CompletionItemKind.EnumMember, f"{p.kind[5:]} value", sort="0"))
    elif p is not None and p.kind == "bool":
        items += [_item(w, T.CompletionItemKind.Keyword, sort="0") for w in ("true", "false")]
    if re.search(r"\boutput\s+[A-Za-z_]*\Z", text[max(0, offset - 40):offset]):
        return [_item(w, T.CompletionItemKind.Event, "output label", sort="0") for w in OUTPUT_LABELS]
    items += _name_items(index, text, line, col)
    return items


def _string_items(text, offset, func, arg_i, keyword) -> list[T.CompletionItem]:
    if func is None and re.search(r'\bimport\s+"[^"]*\Z', text[max(0, offset - 300):offset]):
        names = sorted({p.name for d in stdlib_dirs() for p in d.glob("*.mat")})
        return [_item(n, T.CompletionItemKind.File, "stdlib", sort="0") for n in names]
    b = BUILTINS.get(func or "")
    if b is None or b.name not in ("geometry", "texture"):
        return []
    p = next((p for p in b.params if keyword in (p.name, *p.aliases)), None) if keyword else (
        b.params[arg_i] if arg_i < len(b.params) else None)
    if p is None or not p.name.startswith("layer_"):
        return []
    known = GEOMETRY_LAYERS if b.name == "geometry" else BITMAP_LAYERS
    return [_item(n, T.CompletionItemKind.Value, "conventional layer name", sort="0") for n in known]


def _name_items(index: Index, text: str, line: int, col: int) -> list[T.CompletionItem]:
    items = []
    for b in BUILTINS.values():
        items.append(_item(b.name, T.CompletionItemKind.Function, signature(b), builtin_markdown(b), sort="4"))
    for name, sym in index.functions.items():
        fn = sym.decl
        items.append(_item(name, T.CompletionItemKind.Function,
                           f"fn {name}({', '.join(n for n, _ in fn.params)})", sort="3"))
    imported = set(index.functions)
    after_imports = max((d.span.end_line for d, _ in index.imports), default=0)   # the new import goes there
    for file, fn in stdlib_functions():
        if fn.name in imported or fn.name in BUILTINS:
            continue
        imported.add(fn.name)
        edit = T.TextEdit(T.Range(T.Position(after_imports, 0), T.Position(after_imports, 0)), f'import "{file}"\n')
        items.append(_item(fn.name, T.CompletionItemKind.Function,
                           f"fn {fn.name}({', '.join(n for n, _ in fn.params)}) from {file}", sort="5",
                           edits=[edit]))
    scope = index.enclosing(line, col)
    if isinstance(scope, A.MaterialDecl):
        names = [m.name for m in scope.members if isinstance(m, A.Binding)] + _typed_bindings(text, scope)
        for name in dict.fromkeys(names):
            items.append(_item(name, T.CompletionItemKind.Variable, "binding", sort="2"))
        items.append(_item("output", T.CompletionItemKind.Keyword, sort="7"))
    elif isinstance(scope, A.FnDecl):
        for n, _ in scope.params:
            items.append(_item(n, T.CompletionItemKind.Variable, "parameter", sort="2"))
    else:
        items += [_item(k, T.CompletionItemKind.Keyword, sort="7") for k in ("material", "fn", "import")]
    items += [_item(n, T.CompletionItemKind.Constant, "constant", sort="6") for n in CONSTANT_NAMES]
    return items
