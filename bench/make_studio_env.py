"""Draw the preview's default studio environment.

    python bench/make_studio_env.py [--out matc/data/environments/studio.exr]

matc.run.studio says what is in it.  Deterministic: running it again
without changes to matc rewrites the same pixels (tests/test_preview_env.py
checks that the bundled file is what this draws).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from matc.run.studio import STUDIO_ENVIRONMENT, write_studio  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(STUDIO_ENVIRONMENT))
    args = ap.parse_args(argv)
    write_studio(args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
