"""The run layer: from a source to a result (a baked texture, a texture set, a
preview, a benchmark).  Commands, the language server and ``matc build`` call
it and nothing below it; it calls the compiler, the engines and matc.imageio."""
