"""The VS Code extension folder (editors/vscode): its manifest and language
configuration hold together, its client is valid JavaScript, and `vsce
package` (from the project-local editors/node) turns it into a .vsix."""
from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXT = ROOT / "editors" / "vscode"
NODE = shutil.which("node")
VSCE = ROOT / "editors" / "node" / "node_modules" / ".bin" / "vsce"


def test_manifest_points_at_what_is_there():
    manifest = json.loads((EXT / "package.json").read_text())
    (lang,) = manifest["contributes"]["languages"]
    (grammar,) = manifest["contributes"]["grammars"]
    assert lang["extensions"] == [".mat"] and grammar["language"] == lang["id"]
    assert json.loads((EXT / grammar["path"]).read_text())["scopeName"] == grammar["scopeName"]
    conf = json.loads((EXT / lang["configuration"]).read_text())
    assert conf["comments"] == {"lineComment": "#"}
    assert ["(", ")"] in conf["brackets"] and {"open": "{", "close": "}"} in conf["autoClosingPairs"]
    assert set(conf["indentationRules"]) == {"increaseIndentPattern", "decreaseIndentPattern"}
    assert (EXT / manifest["main"]).is_file()
    assert manifest["contributes"]["configuration"]["properties"]["matc.server.command"]["default"] == \
        ["matc", "lsp"]


@pytest.mark.node
@pytest.mark.skipif(NODE is None, reason="Node.js is not installed")
def test_client_is_valid_javascript():
    subprocess.run([NODE, "--check", str(EXT / "extension.js")], check=True, timeout=60)


@pytest.mark.node
@pytest.mark.slow
@pytest.mark.skipif(NODE is None, reason="Node.js is not installed")
def test_vsce_packages_a_vsix(tmp_path):
    if not VSCE.exists() or not (EXT / "node_modules" / "vscode-languageclient").is_dir():
        pytest.fail("@vscode/vsce or the extension's dependencies are missing: run the npm steps of .ci/run")
    out = tmp_path / "matc.vsix"
    subprocess.run([str(VSCE), "package", "--allow-missing-repository", "-o", str(out)], cwd=EXT,
                   stdin=subprocess.DEVNULL, capture_output=True, check=True, timeout=300)
    names = set(zipfile.ZipFile(out).namelist())
    for need in ("extension/package.json", "extension/extension.js", "extension/language-configuration.json",
                 "extension/syntaxes/matc.tmLanguage.json", "extension/node_modules/vscode-languageclient/node.js"):
        assert need in names, need
