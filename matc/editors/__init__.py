"""Editor and documentation support that ships inside the package (the Pygments lexer)."""
