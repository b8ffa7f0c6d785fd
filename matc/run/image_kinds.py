"""What ``matc build`` uses of the image files, through the run layer: the
kinds a manifest may name (KINDS, by extension) and the pixel type a file's
name and format call for.  Its own module, apart from matc.run.bands, so
that reading a manifest does not start the engines; the names are
matc.imageio.files' own."""
from matc.imageio.files import KINDS, pixel_type_for

__all__ = ["KINDS", "pixel_type_for"]
