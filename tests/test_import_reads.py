"""One run resolves and reads each imported file once (matc.frontend.loader
keeps both in the run state), and only within the run: the checks still
apply to every importing directory, and what runs outside a run (the
language server's worker) or forgets them (matc watch, on each save) sees
the files as they are now."""
from __future__ import annotations

from pathlib import Path

from matc.frontend import loader
from matc.frontend.loader import load_source
from matc.system.run_state import forget_files, run_scope

USES_F = 'import "common.mat"\nmaterial m { output color(front: f(1)) }\n'


def _codes(path: Path) -> list[str]:
    return [d.code for d in load_source(path.read_text(), str(path)).diagnostics]


def _counting(monkeypatch) -> list[str]:
    """The real paths loader reads imports from, as it reads them."""
    reads, read = [], loader._read_import

    def counted(real, name):
        reads.append(real)
        return read(real, name)
    monkeypatch.setattr(loader, "_read_import", counted)
    return reads


def test_one_run_reads_an_import_shared_by_many_files_once(tmp_path, monkeypatch):
    (tmp_path / "common.mat").write_text("fn f(x) = x * 2\n")
    files = [tmp_path / f"g{i}.mat" for i in range(5)]
    for f in files:
        f.write_text(USES_F)
    reads = _counting(monkeypatch)
    with run_scope():
        assert all(_codes(f) == [] for f in files)
    assert reads == [str((tmp_path / "common.mat").resolve())]


def test_outside_a_run_every_load_reads_the_file_as_it_is_now(tmp_path, monkeypatch):
    common, src = tmp_path / "common.mat", tmp_path / "a.mat"
    common.write_text("fn f(x) = x * 2\n")
    src.write_text(USES_F)
    reads = _counting(monkeypatch)
    assert _codes(src) == []
    common.write_text("fn g(x) = x * 2\n")     # the editor saved an edit: f is gone
    assert "E106" in _codes(src) and len(reads) == 2


def test_a_run_that_forgets_its_files_sees_an_edited_import(tmp_path):
    common, src = tmp_path / "common.mat", tmp_path / "a.mat"
    common.write_text("fn f(x) = x * 2\n")
    src.write_text(USES_F)
    with run_scope():
        assert _codes(src) == []
        common.write_text("fn g(x) = x * 2\n")
        forget_files()
        assert "E106" in _codes(src)
        common.write_text("fn f(x) = x * 2\n")
        forget_files()
        assert _codes(src) == []


def test_an_import_found_in_one_directory_is_not_taken_for_another(tmp_path):
    """The same name beside another importer is resolved, and checked, again:
    here a symbolic link out of the project, refused."""
    good, bad, outside = tmp_path / "good", tmp_path / "bad", tmp_path / "outside"
    for d in (good, bad, outside):
        d.mkdir()
    (good / "common.mat").write_text("fn f(x) = x\n")
    (outside / "common.mat").write_text("fn f(x) = x\n")
    (bad / "common.mat").symlink_to(outside / "common.mat")
    (good / "a.mat").write_text(USES_F)
    (bad / "a.mat").write_text(USES_F)
    with run_scope():
        assert _codes(good / "a.mat") == []
        diags = load_source(USES_F, str(bad / "a.mat")).diagnostics
        assert [d.code for d in diags if d.code == "E103"] == ["E103"]
        assert any("outside the project" in d.message for d in diags)
        assert _codes(good / "a.mat") == []


def test_one_run_resolves_the_directories_imports_may_come_from_once(tmp_path, monkeypatch):
    (tmp_path / "common.mat").write_text("fn f(x) = x * 2\n")
    files = [tmp_path / f"g{i}.mat" for i in range(5)]
    for f in files:
        f.write_text(USES_F)
    from matc.system import inputs
    resolved, real = [], inputs.real_path
    monkeypatch.setattr(inputs, "real_path", lambda p: (resolved.append(str(p)), real(p))[1])
    with run_scope():
        assert all(_codes(f) == [] for f in files)
    assert resolved.count(str(tmp_path)) == 1 and len(resolved) == len(set(resolved))


def test_the_file_linted_is_known_by_its_real_path_also_through_links(tmp_path):
    """Its real path is what an import of it is told from: a cycle back to it
    through a linked directory or a linked name reads nothing again."""
    import os
    from matc.system.inputs import real_file
    real = tmp_path / "real"
    real.mkdir()
    (real / "a.mat").write_text("fn f(x) = x\n")
    (tmp_path / "linked").symlink_to(real)
    (real / "b.mat").symlink_to(real / "a.mat")
    for p in (real / "a.mat", tmp_path / "linked" / "a.mat", real / "b.mat", tmp_path / "linked" / "b.mat",
              Path("relative.mat"), tmp_path / "missing.mat"):
        with run_scope():
            assert real_file(p) == os.path.realpath(p), p


def test_an_imported_file_s_function_checks_hold_for_every_file_of_a_run(tmp_path):
    """The checks of an imported file's functions are made once a run
    (loader._fn_checks) and still said to each importer: a function hiding a
    built-in, a parameter named twice, the first of two definitions taken,
    and the importer's own function over the import's."""
    (tmp_path / "lib.mat").write_text("fn noise(x) = x\nfn f(a, a) = a\nfn g(x) = x\nfn g(y) = y * 2\n"
                                      "fn h(x) = x * 3\n")
    files = [tmp_path / f"u{i}.mat" for i in range(3)]
    for f in files:
        f.write_text('import "lib.mat"\nfn h(z) = z\n'
                     "material m { output color(front: g(0.25) + h(0.5)) }\n")

    def found(f):
        loaded = load_source(f.read_text(), str(f))
        messages = sorted(d.message for d in loaded.diagnostics if d.code == "E105")
        return messages, loaded.materials[0].fragments
    alone = found(files[0])
    assert alone[0] == ["function 'noise' would hide the built-in noise()",
                        "parameter 'a' of function 'f' is named twice"]
    with run_scope():
        together = [found(f) for f in files]
    assert [t[0] for t in together] == [alone[0]] * 3
    assert all(t[1] == alone[1] for t in together)    # g is lib's first g, h the file's own: 0.25 + 0.5
    from matc.passes.ranges import value_ranges
    assert {str(r) for r in value_ranges(alone[1]).values()} >= {"0.75"}
