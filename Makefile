# Two commands do all the set-up on a fresh machine:
#   make demo   plan grasp pairs for a bundled object and print them
#   make test   build and run every test (creates the test venv first)
# Everything installs from the registries the project is allowed (crates.io, PyPI, Debian).

CARGO ?= cargo
VENV := .venv
PY := $(VENV)/bin/python
# The test venv holds independent writers of fixture files (plyfile, numpy, ...) and the shipped
# models' check (onnxruntime, pyyaml; no torch).
VENV_STAMP := $(VENV)/.installed
# Honour CARGO_TARGET_DIR when the caller sets one.
BIN := $(or $(CARGO_TARGET_DIR),target)/release/dagdiff

.PHONY: demo test venv deps build lint bench clean

# The calibration links Debian's AprilTag library (libapriltag-dev 3.3.0) through apriltag-sys,
# found by pkg-config (.cargo/config.toml forces that method, so a missing library is a build
# error rather than a silent build of the crate's bundled sources). Installed when missing.
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
deps:
	@if ! dpkg -s libapriltag-dev >/dev/null 2>&1 || ! command -v pkg-config >/dev/null 2>&1; then \
	  if pkg-config --exists apriltag 2>/dev/null; then exit 0; fi; \
	  if command -v apt-get >/dev/null 2>&1; then \
	    echo "installing libapriltag-dev and pkg-config"; \
	    $(SUDO) apt-get update -qq && \
	    $(SUDO) apt-get install -y --no-install-recommends libapriltag-dev pkg-config; \
	  else \
	    echo "libapriltag-dev (AprilTag 3.3) and pkg-config are needed and apt-get is missing: install them" >&2; \
	    exit 1; \
	  fi; \
	fi

build: deps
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

test: deps venv
	$(PY) tests/check_models.py
	$(CARGO) test --locked --all-targets
	$(CARGO) test --locked --doc

lint: deps
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --locked --all-targets -- -D warnings

bench: deps
	$(CARGO) bench --locked

clean:
	rm -rf target $(VENV)
