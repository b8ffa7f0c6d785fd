"""matc's version, in a module of its own at the bottom of the layers: the
report, the caches, the build record and the packages write it, and the
package ``matc`` (which loads the whole API on first use) re-exports it, so
none of them imports the package root."""
__version__ = "0.1.0"
