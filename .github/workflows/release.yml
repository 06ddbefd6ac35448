# Release wheels and the sdist for the public repository's CI (GitHub Actions, maturin's action).
# NOT RUN HERE: this project's own CI is .ci/run -> scripts/test, which builds the manylinux2014 x86_64
# wheel with maturin's zig linker, checks it with auditwheel and smoke-tests it in a fresh virtualenv
# without Rust (scripts/wheel-smoke); scripts/wheels also builds the aarch64 wheel here (auditwheel-checked, not
# run: no aarch64 machine). The macOS and Windows wheels below are built by this workflow only
# and are not tested anywhere yet; pyproject.toml's classifiers claim Linux alone for that reason.
name: release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: read

jobs:
  linux:
    runs-on: ubuntu-latest
    strategy:
      matrix:
        target: [x86_64, aarch64]
    steps:
      - uses: actions/checkout@v4
      - uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          manylinux: "2014"
          args: --release --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: wheels-linux-${{ matrix.target }}
          path: dist

  macos:
    runs-on: ${{ matrix.runner }}
    strategy:
      matrix:
        include:
          - runner: macos-13
            target: x86_64
          - runner: macos-14
            target: aarch64
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          args: --release --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: wheels-macos-${{ matrix.target }}
          path: dist

  windows:
    runs-on: windows-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          architecture: x64
      - uses: PyO3/maturin-action@v1
        with:
          target: x64
          args: --release --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: wheels-windows-x64
          path: dist

  sdist:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: sdist
          path: dist

  # Smoke-test every Linux x86_64 wheel as scripts/wheel-smoke does here: a fresh virtualenv, no Rust.
  smoke-linux:
    needs: [linux]
    runs-on: ubuntu-latest
    steps:
      - uses: actions/download-artifact@v4
        with:
          name: wheels-linux-x86_64
          path: dist
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - run: |
          python -m venv /tmp/v
          /tmp/v/bin/pip install dist/avservo-*.whl
          /tmp/v/bin/python -c "import avservo; r = avservo.simulate(avservo.preset('default', {'solver.duration': 1.0})); assert r.completed"
