"""The man pages: they render without groff warnings, and they keep up with the
code: every command-line option, diagnostic code, built-in, enum word and
fragment field is documented."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import click
import pytest

from matc.ir import fragments as ir
from matc.cli import COMMANDS, cli
from matc.diagnostics import CODES
from matc.frontend.builtins import BUILTINS, ENUM_WORDS, OUTPUT_PARAMS

ROOT = Path(__file__).resolve().parent.parent
MAN = ROOT / "man"
PAGES = sorted(MAN.glob("*.[17]"))


def _source(name: str) -> str:
    return (MAN / name).read_text(encoding="utf-8")


def _plain(roff: str) -> str:
    """The roff source with the escapes that matter for searching undone."""
    text = roff.replace("\\-", "-").replace("\\(dq", '"').replace("\\(aq", "'").replace("\\e", "\\")
    text = re.sub(r"\\f[BIRP]", "", text)
    return text.replace("\\&", "").replace("\\~", " ")


def _section(roff: str, title: str) -> str:
    m = re.search(rf"^\.SH \"?{re.escape(title)}\"?\n(.*?)(?=^\.SH |\Z)", roff, re.M | re.S)
    assert m, f"no section {title}"
    return m.group(1)


def test_the_core_pages_exist():
    for name in ("matc.1", "matc-compile.1", "matc-lint.1", "matc-language.7"):
        assert (MAN / name).is_file(), name


@pytest.mark.groff
@pytest.mark.skipif(shutil.which("groff") is None, reason="groff is not installed")
@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_renders_without_warnings(page):
    r = subprocess.run(["groff", "-man", "-ww", "-z", str(page)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    assert r.stdout == "" and r.stderr == "", r.stderr


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_header_names_the_page(page):
    first = page.read_text(encoding="utf-8").splitlines()[0]
    name, section = page.stem, page.suffix[1:]
    assert first.startswith(f".TH {name.upper()} {section} "), first
    assert re.search(rf"^\.SH NAME\n{re.escape(name.replace('-', chr(92) + '-'))} \\- ",
                     page.read_text(encoding="utf-8"), re.M)


# --------------------------------------------------------------------------- options

def _walk(group: click.Group, ctx: click.Context, path=()):
    """(command path, command, context) for every command under ``group``."""
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        assert cmd is not None, name
        sub = click.Context(cmd, info_name=name, parent=ctx)
        yield path + (name,), cmd, sub
        if isinstance(cmd, click.Group):
            yield from _walk(cmd, sub, path + (name,))


def _commands():
    # with matc's own settings: click caches a command's help option from the
    # first context that asks, so a bare Context here left `matc -h` unknown
    # to every later in-process run of the worker
    ctx = click.Context(cli, info_name="matc", **cli.context_settings)
    yield ("matc",), cli, ctx
    yield from ((("matc",) + p, c, x) for p, c, x in _walk(cli, ctx))


def _long_options(cmd: click.Command, ctx: click.Context) -> list[str]:
    out = []
    for p in cmd.get_params(ctx):
        if isinstance(p, click.Option):
            out += [o for o in p.opts + p.secondary_opts if o.startswith("--")]
    return out


COMMAND_LIST = list(_commands())


def test_every_registered_command_is_found():
    names = {" ".join(p) for p, _, _ in COMMAND_LIST}
    assert {"matc", "matc compile", "matc lint"} <= names


@pytest.mark.parametrize("path, cmd, ctx", COMMAND_LIST, ids=[" ".join(p) for p, _, _ in COMMAND_LIST])
def test_every_long_option_is_in_the_commands_page(path, cmd, ctx):
    page = MAN / ("-".join(path) + ".1")
    assert page.is_file(), f"{' '.join(path)} has no man page {page.name}"
    text = _plain(page.read_text(encoding="utf-8"))
    options = _long_options(cmd, ctx)
    assert "--help" in options
    missing = [o for o in options if not re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", text)]
    assert not missing, f"{page.name} does not document {missing}"


@pytest.mark.parametrize("path, cmd, ctx", COMMAND_LIST, ids=[" ".join(p) for p, _, _ in COMMAND_LIST])
def test_every_short_option_is_in_the_commands_page(path, cmd, ctx):
    page = MAN / ("-".join(path) + ".1")
    if not page.is_file():
        pytest.skip("no page (reported by the long-option test)")
    text = _plain(page.read_text(encoding="utf-8"))
    shorts = [o for p in cmd.get_params(ctx) if isinstance(p, click.Option)
              for o in p.opts if re.fullmatch(r"-[A-Za-z]", o)]
    missing = [o for o in shorts if not re.search(rf"(?<![\w-]){re.escape(o)}(?![A-Za-z-])", text)]
    assert not missing, f"{page.name} does not document {missing}"


def test_matc1_lists_every_subcommand_in_see_also():
    see_also = _plain(_section(_source("matc.1"), "SEE ALSO"))
    for name in COMMANDS:
        assert re.search(rf"\bmatc-{name} \(1\)", see_also), f"matc(1) SEE ALSO lacks matc-{name}(1)"
    assert "matc-language (7)" in see_also


def test_pages_agree_on_exit_status():
    for name in ("matc.1", "matc-compile.1", "matc-lint.1"):
        status = _plain(_section(_source(name), "EXIT STATUS"))
        for code in ("0", "1", "2"):
            assert re.search(rf"^\.B {code}$", status, re.M), (name, code)


# --------------------------------------------------------------------------- the language page

LANG = _plain(_source("matc-language.7"))


@pytest.mark.parametrize("code", sorted(CODES))
def test_every_diagnostic_code_is_documented(code):
    c = CODES[code]
    diagnostics = _plain(_section(_source("matc-language.7"), "DIAGNOSTICS"))
    assert re.search(rf"^\.B {code} {re.escape(c.name)}$", diagnostics, re.M), \
        f"matc-language(7) DIAGNOSTICS lacks '.B {code} {c.name}'"


def test_no_undocumented_codes_are_invented():
    diagnostics = _section(_source("matc-language.7"), "DIAGNOSTICS")
    documented = set(re.findall(r"^\.B ([EWN]\d{3}) ", diagnostics, re.M))
    assert documented == set(CODES)


def test_semantics_section_has_its_markers():
    section = _section(_source("matc-language.7"), "SEMANTICS")
    lines = section.strip("\n").splitlines()
    assert lines[0] == '.\\" BEGIN SEMANTICS'
    assert lines[-1] == '.\\" END SEMANTICS'


def _builtins_section() -> str:
    return _plain(_section(_source("matc-language.7"), "BUILT-IN CALLS"))


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_every_builtin_is_documented_with_its_parameters(name):
    b = BUILTINS[name]
    m = re.search(rf"^\.(?:B|BI) \"?{re.escape(name)}\((.*)$", _builtins_section(), re.M)
    assert m, f"built-in {name}() is not documented"
    signature = m.group(1)
    positions = [signature.find(p.name) for p in b.params]
    assert all(i >= 0 for i in positions), f"{name}(): parameters missing from {signature!r}"
    assert positions == sorted(positions), f"{name}(): parameters out of order in {signature!r}"
    for p in b.params:
        kind = p.kind
        assert kind in signature, f"{name}(): kind {kind} of {p.name} not shown"


def test_builtin_defaults_are_shown():
    section = _builtins_section()
    for b in BUILTINS.values():
        line = re.search(rf"^\.(?:B|BI) \"?{re.escape(b.name)}\((.*)$", section, re.M).group(1)
        for p in b.params:
            if isinstance(p.default, str) and p.kind.startswith("enum:"):
                assert f"{p.name}: {p.kind} = {p.default}" in line, (b.name, p.name)
            elif isinstance(p.default, str):
                assert f'{p.name}: {p.kind} = "{p.default}"' in line, (b.name, p.name)
            elif isinstance(p.default, bool):
                assert f"{p.name}: {p.kind} = {str(p.default).lower()}" in line, (b.name, p.name)


def test_output_parameters_are_documented():
    for p in OUTPUT_PARAMS:
        assert re.search(rf"\b{p.name}: frag = none\b", LANG)


@pytest.mark.parametrize("kind", sorted(ENUM_WORDS))
def test_every_enum_word_is_documented(kind):
    section = _plain(_section(_source("matc-language.7"), "ENUMERATION WORDS"))
    for word, value in ENUM_WORDS[kind].items():
        assert re.search(rf"^\.B {word}$", section, re.M), f"enum word {word} ({kind}) is missing"


@pytest.mark.parametrize("cls", list(ir.FRAGMENT_CLASSES.values()), ids=lambda c: c.__name__)
def test_every_fragment_is_documented_with_its_fields_in_wire_order(cls):
    section = _plain(_section(_source("matc-language.7"), "FRAGMENTS"))
    name = cls.TYPE.name.lower()
    m = re.search(rf"^\.B {name} \[{int(cls.TYPE)}\]\n(.*?)(?=^\.TP|^\.PP|\Z)", section, re.M | re.S)
    assert m, f"fragment {name} [{int(cls.TYPE)}] is not documented"
    body = m.group(1)
    at = 0
    for wf in ir.wire_fields(cls):
        hit = re.compile(rf"(?<![\w]){re.escape(wf.name)}(?![\w])").search(body, at)
        assert hit, f"{name}: field {wf.name} missing or out of wire order in {body!r}"
        at = hit.end()


def test_limits_match_the_code():
    limits = _plain(_section(_source("matc-language.7"), "LIMITS"))
    from matc.limits import MAX_NESTING as MAX_DEPTH
    for n in (ir.NAME_MAX_BYTES, ir.RAMP_MAX_POINTS, ir.MAX_FRAGMENTS, MAX_DEPTH):
        assert str(n) in limits, n


def test_stdlib_functions_listed_are_the_ones_common_mat_defines():
    common = (ROOT / "matc" / "data" / "stdlib_materials" / "common.mat").read_text(encoding="utf-8")
    defined = set(re.findall(r"^fn (\w+)\(", common, re.M))
    m = re.search(r"\(functions: ([^)]*)\)", LANG.replace("\n", " "))
    assert m, "the IMPORTS section lists common.mat's functions"
    listed = {w.strip() for w in m.group(1).split(",")}
    assert listed == defined
