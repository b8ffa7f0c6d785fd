"""One module per ``matc`` subcommand; each defines a click ``command``."""
