"""Letting go of an OpenImageIO output whose file is being thrown away (a
failed or interrupted bake, set or preview): the one place every writer's
abandon goes through."""
from __future__ import annotations


def discard_output(out) -> None:
    """Close an OpenImageIO output whose file is being thrown away, with what
    its format's library prints of the unfinished file (libpng's "No IDATs
    written into file", straight to file descriptor 2) kept off standard
    error: the run says once, at the edge, that nothing was left half-written."""
    import os
    import sys
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):      # no standard error to keep clean
        out.close()
        return
    try:
        quiet = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(quiet, 2)
        finally:
            os.close(quiet)
        out.close()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
