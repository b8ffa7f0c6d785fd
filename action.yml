# A composite GitHub Action: install matc from this repository, annotate the
# pull request with every finding in the materials, and write SARIF for
# github/codeql-action/upload-sarif.  The README shows a workflow.
name: matc lint
description: Check matc materials; annotate every finding and write a SARIF report for code scanning.
inputs:
  files:
    description: Files or bash glob patterns (** included), separated by spaces.
    default: '**/*.mat'
  fail-on:
    description: Fail the step on findings at or above this severity (error, warning, note or never).
    default: error
  sarif-file:
    description: Where to write the SARIF report.
    default: matc.sarif
outputs:
  sarif-file:
    description: The SARIF report written, for upload-sarif's sarif_file.
    value: ${{ steps.lint.outputs.sarif-file }}
runs:
  using: composite
  steps:
    - name: Install matc
      shell: bash
      env:
        MATC_SOURCE: ${{ github.action_path }}
      # A virtual environment of its own: the runner's system Python may be
      # externally managed (PEP 668).
      run: |
        python3 -m venv "$RUNNER_TEMP/matc-venv"
        "$RUNNER_TEMP/matc-venv/bin/python" -m pip install --quiet "$MATC_SOURCE"
        echo "$RUNNER_TEMP/matc-venv/bin" >> "$GITHUB_PATH"
    - name: matc lint
      id: lint
      shell: bash
      # Inputs reach the script through the environment, never pasted into it.
      env:
        INPUT_FILES: ${{ inputs.files }}
        INPUT_FAIL_ON: ${{ inputs.fail-on }}
        INPUT_SARIF_FILE: ${{ inputs.sarif-file }}
      run: |
        shopt -s globstar nullglob
        read -ra patterns <<< "$INPUT_FILES"
        files=()
        for p in "${patterns[@]}"; do files+=($p); done
        if [ ${#files[@]} -eq 0 ]; then
          echo "::error title=matc lint::no file matches '$INPUT_FILES'"
          exit 1
        fi
        echo "sarif-file=$INPUT_SARIF_FILE" >> "$GITHUB_OUTPUT"
        # The report for code scanning, whatever it finds (2: a file could not be read).
        status=0
        matc lint --format sarif --fail-on never -o "$INPUT_SARIF_FILE" "${files[@]}" || status=$?
        # Annotations on the pull request; their exit status is the step's.
        matc lint --format github --fail-on "$INPUT_FAIL_ON" "${files[@]}" || exit $?
        exit $status
