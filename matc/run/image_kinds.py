"""What ``matc build`` and the commands use of the image files, through the
run layer: the kinds a manifest may name (KINDS, by extension), the pixel
type a file's name and format call for, and a map's role (colour or data).  Its own module, apart from matc.run.bands, so
that reading a manifest does not start the engines; the names are
matc.imageio.files' own."""
from matc.imageio.files import KINDS, map_role, pixel_type_for

__all__ = ["KINDS", "map_role", "pixel_type_for"]
