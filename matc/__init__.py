"""matc: a compiler for Verse material fragment graphs."""
__version__ = "0.1.0"
