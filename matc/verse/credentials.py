"""Where the Verse name and password come from: $MATC_VERSE_USER and
$MATC_VERSE_PASSWORD, else a config file, else a prompt (only when standard
input is a terminal).  Never from the command line, never printed.

The config file ($MATC_VERSE_CONFIG, default ~/.config/matc/verse.toml, or
under $XDG_CONFIG_HOME) is TOML read as data: top-level ``user`` and
``password``, and per server a table ``[servers."HOST:PORT"]`` with the same
keys, which wins.  It must not be readable by group or others (on systems
with POSIX modes); matc refuses it otherwise (E945).
"""
from __future__ import annotations

import getpass
import os
import sys
from pathlib import Path
from typing import Optional

from matc.limits import MAX_TEXT_BYTES
from matc.system.inputs import ReadError, read_file
from matc.verse.transport import fail

ENV_USER, ENV_PASSWORD, ENV_CONFIG = "MATC_VERSE_USER", "MATC_VERSE_PASSWORD", "MATC_VERSE_CONFIG"


def config_path() -> Path:
    if os.environ.get(ENV_CONFIG):
        return Path(os.environ[ENV_CONFIG])
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "matc" / "verse.toml"


def _from_config(server: str) -> tuple[Optional[str], Optional[str]]:
    path = config_path()
    try:
        st = path.stat()
    except OSError:
        return None, None
    if os.name == "posix" and st.st_mode & 0o077:
        raise fail("E945", f"{path}: the Verse credentials file is readable or writable by group or others "
                           f"(mode {st.st_mode & 0o777:o}); make it private (chmod 600) and try again")
    try:
        import tomllib
    except ImportError:         # pragma: no cover - Python < 3.11
        import tomli as tomllib
    try:        # through the one bounded reader: a FIFO, a device or a huge file is refused, not waited on
        data = tomllib.loads(read_file(str(path), MAX_TEXT_BYTES).decode("utf-8"))
    except ReadError as e:
        raise fail("E945", f"the Verse credentials file: {e}")
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise fail("E945", f"{path}: cannot read the Verse credentials file: {e}")
    section = data.get("servers", {}).get(server, {}) if isinstance(data.get("servers"), dict) else {}
    if not isinstance(section, dict):
        section = {}

    def pick(key):
        v = section.get(key, data.get(key))
        if v is not None and not isinstance(v, str):
            raise fail("E945", f"{path}: {key} must be a string")
        return v
    return pick("user"), pick("password")


def credentials(server: str) -> tuple[str, str]:
    """(name, password) for ``server`` ("HOST:PORT").  With none given anywhere
    and no terminal: the login name and an empty password (a server that
    checks will refuse, E941)."""
    user, password = os.environ.get(ENV_USER), os.environ.get(ENV_PASSWORD)
    if user is None or password is None:
        c_user, c_password = _from_config(server)
        user = user if user is not None else c_user
        password = password if password is not None else c_password
    if user is None:
        try:
            user = getpass.getuser()
        except Exception:          # no login name (a container without passwd entry)
            user = "matc"
    if password is None:
        if sys.stdin is not None and sys.stdin.isatty():
            password = getpass.getpass(f"Verse password for {user}@{server}: ")
        else:
            password = ""
    return user, password
