"""The README's two opening commands: the first installs matc into a virtual
environment on a fresh Debian 12 (as root or as a user), the second is what
CI runs, word for word; and no link of the README leaves the repository."""
from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text("utf-8")
COMMANDS = re.findall(r"^```sh\n(.*?)\n```$", README, re.S | re.M)


def test_the_readme_opens_with_two_one_line_commands():
    assert len(COMMANDS) >= 2
    assert all("\n" not in c for c in COMMANDS[:2])
    assert README.index("```sh") < README.index("\n---\n")


def test_ci_runs_the_second_command_as_written():
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    assert COMMANDS[1] in run
    assert COMMANDS[1].endswith("&& bash .ci/test && . .venv/bin/activate && python -m pytest -p no:cacheprovider -n auto --dist worksteal")
    test = (ROOT / ".ci" / "test").read_text()
    for step in ("python3 -m venv", "pip install", "-e '.[test,", "npm install --prefix .ci",
                 "@microsoft/sarif-multitool@", "ruff check", "matc fmt --check matc/data/stdlib_materials"):
        assert step in test, step


def test_the_first_command_uses_a_virtual_environment():
    """Debian 12's Python refuses a system-wide pip install (PEP 668): the
    command makes a venv (with python3-venv, which a fresh Debian lacks)
    and installs into it."""
    first = COMMANDS[0]
    order = ["apt-get update", "apt-get install -y python3-venv", "python3 -m venv .venv", ". .venv/bin/activate",
             "pip install -e .", "matc compile matc/data/stdlib_materials/marble.mat"]
    positions = [first.index(step) for step in order]
    assert positions == sorted(positions), first
    assert "--break-system-packages" not in first and "sudo pip" not in first


def _apt_prefix(command: str, uid: int, tmp_path: Path) -> list[str]:
    """What the commands' apt-get words run as for ``uid``: the part before
    the first ``&&``, with id, sudo and apt-get replaced by recorders."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    log = tmp_path / "log"
    for name, body in (("id", f'echo {uid}'), ("sudo", f'echo "sudo $*" >> {log}'),
                       ("apt-get", f'echo "apt-get $*" >> {log}')):
        (bin_dir / name).write_text(f"#!/bin/sh\n{body}\n")
        (bin_dir / name).chmod(0o755)
    head = command.split(" && ")[0]
    subprocess.run(["bash", "-c", head], env={**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"}, check=True,
                   timeout=30)
    return log.read_text().splitlines()


def test_apt_get_runs_directly_as_root_and_through_sudo_as_a_user(tmp_path):
    for i, command in enumerate(COMMANDS[:2]):
        for uid, expected in ((0, "apt-get update"), (1000, "sudo apt-get update")):
            where = tmp_path / f"{i}-{uid}"
            where.mkdir()
            assert _apt_prefix(command, uid, where) == [expected], command


LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_no_link_leaves_the_repository():
    assert not re.search(r"\b(?:https?|ftp)://", README)
    links = LINK.findall(README)
    assert links                                 # the gallery at least
    for target in links:
        assert ":" not in target.split("/")[0], target
        assert (ROOT / target.split("#")[0]).exists(), target
