# Two commands do all the set-up on a fresh machine:
#   make demo   plan grasp pairs for a bundled object and print them
#   make test   build and run every test (creates the test venv first)
# Everything installs from the registries the project is allowed (crates.io, PyPI).

CARGO ?= cargo
VENV := .venv
PY := $(VENV)/bin/python
# The test venv holds independent writers of fixture files (plyfile, numpy, ...) and the shipped
# models' check (onnxruntime, pyyaml; no torch).
VENV_STAMP := $(VENV)/.installed
# Honour CARGO_TARGET_DIR when the caller sets one.
BIN := $(or $(CARGO_TARGET_DIR),target)/release/dagdiff

.PHONY: demo test venv build lint bench clean

build:
	$(CARGO) build --release --locked

demo: build venv
	$(BIN) check-config --config config/dagdiff.yaml
	$(BIN) objects --out out/objects
	$(BIN) plan --config config/dagdiff.yaml --cloud out/objects/tray.ply --top-k 5

venv: $(VENV_STAMP)

$(VENV_STAMP): tests/requirements.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
	touch $@

test: venv
	$(PY) tests/check_models.py
	$(CARGO) test --locked --all-targets
	$(CARGO) test --locked --doc

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --locked --all-targets -- -D warnings

bench:
	$(CARGO) bench --locked

clean:
	rm -rf target $(VENV)
