"""The language server (``matc lsp``): matc's front end, lint and formatter for editors."""
