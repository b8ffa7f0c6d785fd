# pre-commit hooks for matc materials (see the README, "In CI: pre-commit and
# GitHub").  Both hooks install matc from this repository into pre-commit's
# own environment.
- id: matc-lint
  name: matc lint
  description: Check matc materials and report every finding (exit 1 on errors).
  entry: matc lint
  language: python
  files: '\.mat$'
  types: [file]
- id: matc-fmt
  name: matc fmt
  description: Lay out matc materials in the one canonical layout (rewrites them in place).
  entry: matc fmt
  language: python
  files: '\.mat$'
  types: [file]
