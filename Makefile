# Framewright: every target sets up what it needs on a fresh Debian machine.
SHELL := /bin/bash
PY_BOOT ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.stamp-installed
APT_PACKAGES := libusb-1.0-0 libsystemd-dev pkg-config chromium chromium-driver mosquitto libnss3-tools
EXTRAS := realsense,llm,systemd,onnx,ur,ifc,optimal,arm,dev
ARCH := $(shell uname -m)
ifeq ($(ARCH),x86_64)
# The native llama.cpp build picks AMX kernels that crash on some x86 CPUs.
LLAMA_CMAKE := -DGGML_NATIVE=OFF -DGGML_AVX2=ON -DGGML_FMA=ON -DGGML_F16C=ON
else
LLAMA_CMAKE :=
endif

.PHONY: train-match test-box test-field fleet-soak fleet-load setup test run bench lint clean apt image image-test lock

setup: $(STAMP)

apt:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory apt
	@test -x $(PY) || $(PY_BOOT) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip setuptools wheel
	CMAKE_ARGS="$(LLAMA_CMAKE)" $(PY) -m pip install -q -e ".[$(EXTRAS)]"
	@touch $(STAMP)

test: setup
	$(PY) -m pytest tests

# The demo starts from an empty table each time; `make run RUN_ARGS=` resumes from the store.
RUN_ARGS ?= --fresh
run: setup
	$(VENV)/bin/framewright run $(RUN_ARGS)

# The fleet outage test with the one-minute outage of issue 16 (make test uses 3 s).
fleet-soak: setup
	FLEET_OUTAGE_S=60 $(PY) -m pytest -q tests/fleet/test_link.py -k outage

# A thousand cells through Debian's mosquitto on loopback (real TLS), the broker restarted and
# the fleet page SIGKILLed once each; ends with "fleet load: C cells, S sent, L lost, D duplicates shown".
fleet-load: setup
	$(PY) -m tests.bench.fleet_load

# The service as real processes booting with a part missing (no camera, no CAN bus, a damaged
# store, a root-owned LED delay_on): HTTP within 10 s, /health names the part. And SIGKILLed
# while CANopen / UR twins move: every arm stops by itself (tests/box/test_cobot_kill.py).
test-box: setup
	FRAMEWRIGHT_BOX_TESTS=1 $(PY) -m pytest -q tests/box/test_boot.py tests/box/test_cobot_kill.py

# Field updates against `framewright run` as real processes (browser, software slots).
test-field: setup
	FRAMEWRIGHT_FIELD_TESTS=1 $(PY) -m pytest -q tests/updates -k field

# Faults x phases x robot kinds (CANopen twins, UR emulators) plus people at a co-lift, each
# cell as real processes, two side by side; ends `fault matrix: N cells, M unsafe` (docs/safety.md).
.PHONY: fault-matrix
fault-matrix: setup
	$(PY) -m tests.faultmatrix.run --jobs 2

bench: setup
	$(PY) -m tests.bench.run_all

# Dev only: the learned Match agent of the `onnx` back-end (models/match-mlp.onnx), fitted on
# 24 simulator frames of seed 4242 (never an evaluation seed), seeded; then update its sha256
# in models/manifest.yaml. Minutes on one CPU; the box needs only onnxruntime.
TRAIN_DIR := build/train-match
train-match: setup
	$(VENV)/bin/framewright design import configs/designs/reference-frame.dxf --out $(TRAIN_DIR)/design
	$(VENV)/bin/framewright sim dataset --design $(TRAIN_DIR)/design/components.json --out $(TRAIN_DIR)/ds --seed 4242 --indoor 16 --outdoor 8
	$(VENV)/bin/framewright models train-match --design $(TRAIN_DIR)/design/components.json --dataset $(TRAIN_DIR)/ds --out models/match-mlp.onnx --seed 27

lint: setup
	$(VENV)/bin/ruff check appliance drivers tests
	$(VENV)/bin/mypy appliance drivers

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache

# The box: a .deb with a hashed, bundled wheelhouse (image-build/README.md). The runtime
# extras only: no dev/test tools, no onnx (unused), no ortools (`plan optimal` is a desk tool).
BOX_EXTRAS := realsense llm systemd ur ifc
# PyPI has no aarch64 wheels of pyrealsense2 and ifcopenshell: on the Jetson pyrealsense2 is
# built from librealsense (EXTRA_WHEELS, image-build/README.md) and IFC import is left out.
BOX_EXTRAS_ARM64 := llm systemd ur
IMAGE_APT := debootstrap dpkg-dev
image: setup
	@$(PY) image-build/lock-check.py image-build/lock/amd64-py311.txt $(BOX_EXTRAS) && \
	  $(PY) image-build/lock-check.py image-build/lock/arm64-py310.txt $(BOX_EXTRAS_ARM64) || \
	  $(MAKE) --no-print-directory lock
	image-build/build-deb.sh

# Installs the .deb into a clean debootstrapped bookworm root with no network for the install.
image-test: image
	@missing=""; for p in $(IMAGE_APT); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; fi
	image-build/image-test.sh

# Re-resolve the locks (hashes of every file of each pinned version) after a dependency change.
lock: setup
	$(PY) -m pip install -q uv
	for target in amd64:3.11:x86_64-manylinux_2_36 arm64:3.10:aarch64-manylinux_2_35; do \
	  IFS=: read arch py plat <<< "$$target"; \
	  if [ $$arch = arm64 ]; then extras="$(addprefix --extra ,$(BOX_EXTRAS_ARM64))"; \
	  else extras="$(addprefix --extra ,$(BOX_EXTRAS))"; fi; \
	  $(VENV)/bin/uv pip compile pyproject.toml $$extras \
	    --generate-hashes --no-header -q --python-version $$py --python-platform $$plat \
	    -o image-build/lock/$$arch-py$${py/./}.txt; \
	done

