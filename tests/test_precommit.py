"""The pre-commit hooks (.pre-commit-hooks.yaml), end to end: `pre-commit run`
in scratch projects whose .pre-commit-config.yaml names this repository.

pre-commit installs matc (and lark, click, numpy, OpenImageIO) into an
environment of its own with pip, so this needs the package index: away from
CI, where that fails, the test is skipped saying so; in CI (CI=true) it
fails.  The GitHub Action (action.yml) is checked for what it must say."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GOOD = "material red {\n    output color(front: rgb(1, 0, 0))\n}\n"
UGLY = "material red {output color(front:rgb(1,0,0))}\n"
BAD = "material m {\n    output color(front: nowhere)\n}\n"


def _git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True, timeout=60)


@pytest.fixture(scope="module")
def hooks(tmp_path_factory):
    """(hook repository, revision, pre-commit home) shared by the module: this
    checkout's tracked files as they are now (uncommitted edits included, as
    `pre-commit try-repo` would take them), committed to a scratch repository
    that a project's .pre-commit-config.yaml names, and one pre-commit store,
    so matc is installed into a hook environment once, not once a run
    (try-repo makes a new store every time: ~9 CPU s of pip each)."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    try:
        import pre_commit  # noqa: F401
    except ImportError:
        pytest.skip("pre-commit is not installed (pip install -e '.[test]' installs it)")
    base = tmp_path_factory.mktemp("pre-commit")
    repo = base / "hooks"
    names = _git("ls-files", "-z", cwd=ROOT).stdout.split("\0")
    for name in filter(None, names):
        src = ROOT / name
        if src.is_file() and not src.is_symlink():
            (repo / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, repo / name)
    _git("init", "-q", cwd=repo)
    _git("add", "-A", cwd=repo)
    _git("-c", "user.name=matc tests", "-c", "user.email=tests@matc.invalid", "commit", "-q", "-m", "hooks",
         cwd=repo)
    rev = _git("rev-parse", "HEAD", cwd=repo).stdout.strip()
    return repo, rev, base / "home"


def _project(project: Path, hooks, files: dict[str, str]) -> Path:
    """A git repository at ``project`` whose .pre-commit-config.yaml names the
    hooks, with ``files`` staged."""
    repo, rev, _ = hooks
    _git("init", "-q", cwd=project)
    (project / ".pre-commit-config.yaml").write_text(
        f"repos:\n-   repo: {json.dumps(repo.as_uri())}\n    rev: {rev}\n    hooks:\n"
        "    -   id: matc-fmt\n    -   id: matc-lint\n")
    _git("add", ".pre-commit-config.yaml", cwd=project)
    _stage(project, files)
    return project


def run_hooks(project: Path, hooks, *args: str):
    """`pre-commit run ARGS` in ``project``, as a project that uses the hooks runs them."""
    home = hooks[2]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("GIT_", "PRE_COMMIT"))}
    # pip compiles every module it installs (numpy's tests and all: ~3.5 CPU s of the install); the hooks
    # import a few, so they are compiled when first imported and kept in the scratch environment instead.
    # The hooks run the matc that pre-commit installed, not the checkout's (PYTHONPATH).
    env.update(PRE_COMMIT_HOME=str(home), PRE_COMMIT_COLOR="never", MATC_DEBUG="", PIP_NO_COMPILE="1")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.pop("PYTHONPATH", None)
    try:
        r = subprocess.run([sys.executable, "-m", "pre_commit", "run", *args], cwd=project, env=env,
                           capture_output=True, text=True, timeout=1200)
    except subprocess.TimeoutExpired:
        if os.environ.get("CI"):
            raise
        pytest.skip("pre-commit took over 20 minutes installing its hook environment (no package index?)")
    out = r.stdout + r.stderr
    if "An unexpected error has occurred" in out and "Installing environment" in out:
        log = (home / "pre-commit.log").read_text(errors="replace")[-3000:] if (home / "pre-commit.log").exists() \
            else out[-3000:]
        if os.environ.get("CI"):
            pytest.fail(f"pre-commit could not install the hooks' environment:\n{log}")
        pytest.skip("pre-commit could not install matc into its hook environment (it needs the package "
                    f"index, which CI reaches): {log.strip().splitlines()[-1] if log.strip() else out}")
    return r.returncode, out


def _stage(repo: Path, files: dict[str, str]):
    for name, text in files.items():
        (repo / name).write_text(text)
    _git("add", *files, cwd=repo)


@pytest.mark.network
@pytest.mark.slow
def test_the_hooks_through_pre_commit_run(hooks, tmp_path_factory):
    """Three projects, one hook environment (one test, so that pytest-xdist
    does not install it once a worker): findings fail and fmt reformats;
    clean files pass; one hook chosen by id runs alone."""
    def project(files):
        return _project(tmp_path_factory.mktemp("project"), hooks, files)

    bad = project({"bad.mat": BAD, "ugly.mat": UGLY, "notes.txt": "material x {\n"})
    status, out = run_hooks(bad, hooks, "--all-files")
    assert status == 1, out
    # matc-lint ran on the .mat files only, and said what is wrong where.
    assert "matc lint" in out and "bad.mat:2:25: error:" in out and "[E104]" in out, out
    assert "notes.txt" not in out
    # matc-fmt rewrote the file it could, as pre-commit shows.
    assert "files were modified by this hook" in out, out
    assert (bad / "ugly.mat").read_text() == GOOD
    assert (bad / "bad.mat").read_text() == BAD

    good = project({"good.mat": GOOD})
    status, out = run_hooks(good, hooks, "--all-files")
    assert status == 0, out
    assert out.count("Passed") == 2, out

    ugly = project({"ugly.mat": UGLY})
    status, out = run_hooks(ugly, hooks, "matc-lint", "--all-files")
    assert status == 0, out                    # lint finds nothing wrong with the layout
    assert "matc fmt" not in out and (ugly / "ugly.mat").read_text() == UGLY


def test_hooks_file_declares_both_hooks():
    text = (ROOT / ".pre-commit-hooks.yaml").read_text()
    for hook in ("matc-lint", "matc-fmt"):
        assert f"- id: {hook}" in text
    assert text.count("language: python") == 2 and text.count("files: '\\.mat$'") == 2


# --------------------------------------------------------------------------- the GitHub Action

def test_action_is_composite_lints_with_annotations_and_writes_sarif():
    text = (ROOT / "action.yml").read_text()
    assert "using: composite" in text or "using: 'composite'" in text or 'using: "composite"' in text
    assert "--format github" in text and "--format sarif" in text
    assert "pip install" in text and "inputs.sarif-file" in text
    readme = (ROOT / "README.md").read_text()
    assert "github/codeql-action/upload-sarif" in readme and "sarif_file:" in readme


def _action():
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load((ROOT / "action.yml").read_text())


def _run_lint_step(tmp_path, **inputs):
    """The action's lint step, run by bash as a runner runs it: its inputs in
    the environment (defaults, then ``inputs``), matc already installed."""
    action = _action()
    step = next(s for s in action["runs"]["steps"] if s.get("id") == "lint")
    assert "${{" not in step["run"]              # inputs come through the environment only
    values = {name: spec.get("default", "") for name, spec in action["inputs"].items()} | inputs
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GITHUB_OUTPUT": str(tmp_path / "github_output")}
    for var, expr in step["env"].items():
        env[var] = values[expr.removeprefix("${{ inputs.").removesuffix(" }}")]
    return subprocess.run(["bash", "-e", "-c", step["run"]], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.slow
def test_action_lint_step_annotates_and_writes_sarif(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "bad.mat").write_text(BAD)
    (tmp_path / "my good.mat").write_text(GOOD)
    r = _run_lint_step(tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert r.stdout.startswith("::error file=sub/bad.mat,line=2,col=25"), r.stdout
    doc = json.loads((tmp_path / "matc.sarif").read_text())
    assert [res["ruleId"] for res in doc["runs"][0]["results"]] == ["E104"]
    assert "sarif-file=matc.sarif" in (tmp_path / "github_output").read_text()


def test_action_lint_step_passes_clean_files_and_fails_on_no_match(tmp_path):
    (tmp_path / "my good.mat").write_text(GOOD)
    r = _run_lint_step(tmp_path, **{"sarif-file": "report.sarif"})
    assert r.returncode == 0 and r.stdout == "", r.stdout + r.stderr
    assert json.loads((tmp_path / "report.sarif").read_text())["runs"][0]["results"] == []
    r = _run_lint_step(tmp_path, files="nothing/*.mat")
    assert r.returncode == 1 and r.stdout.startswith("::error title=matc lint::no file matches"), r.stdout
