# make setup: .venv (Python 3.11) with the pinned requirements (requirements.txt, which
#             includes requirements-ros.txt), then colcon-build ros2_ws.
# make demo:  the main job (breganon-pi-step, lockstep, separate processes, recorded).
# make check: lint (ruff check), format (ruff format --check) and types (mypy on the
#             ROS-free layers); configured in pyproject.toml. The pre-commit hooks run
#             the same tools (.pre-commit-config.yaml).
# make test:  make check, make docs, then the test suite (on two workers, then the realtime tests
#             alone), why any test skipped (a by-hand test on a machine that could not
#             hold the rate says it with its figures), and the slowest tests.
# make doctest: the numpydoc Examples of the ROS-free modules, run as doctests.
# make docs-figures: every figure in the docs, made again by the commands its pages name.
# make docs:  the Sphinx site in docs/_build/html, with -W (a warning is an error); the
#             node reference is generated from the nodes, the CLI's from its parser.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
SITE := $(VENV)/lib/python3.11/site-packages
PACKAGES := aeropend_msgs_util aeropend_plant aeropend_control aeropend_bringup
SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.xml' \
             -o -name '*.cfg' -o -path '*/resource/*' \) -not -path '*/__pycache__/*')
SCENARIO ?= breganon-pi-step

.PHONY: setup check demo test bench clean docs doctest docs-figures

setup: ros2_ws/install/.built

$(VENV)/.installed: requirements.txt requirements-ros.txt requirements-docs.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

# colcon builds with the venv's interpreter; the .pth file puts the installed packages on
# the venv's path (what sourcing install/setup.bash does on a full ROS install), and
# bin/aeropend is the CLI.
ros2_ws/install/.built: $(VENV)/.installed $(SOURCES)
	cd ros2_ws && ../$(PY) -m colcon --log-base log build --base-paths src \
	  --build-base build --install-base install --event-handlers console_direct- \
	  summary+ > /dev/null
	for p in $(PACKAGES); do echo "$(CURDIR)/ros2_ws/install/$$p/lib/python3.11/site-packages"; \
	  done > $(SITE)/aeropend_workspace.pth
	printf '#!%s\nimport os, sys\nos.environ.setdefault("AEROPEND_ROOT", "%s")\nfrom aeropend_bringup.executables import aeropend\nsys.exit(aeropend())\n' \
	  "$(CURDIR)/$(PY)" "$(CURDIR)" > $(VENV)/bin/aeropend
	chmod +x $(VENV)/bin/aeropend
	touch $@

demo: setup
	$(VENV)/bin/aeropend scenario $(SCENARIO) --out out/$(SCENARIO)

# Needs only the venv's tools: mypy reads the sources under src/, not the colcon install.
check: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# The tests that run no realtime graph run on two workers (each claims its own ROS domain;
# lockstep runs are deterministic, so sharing the cores makes them slower, not different);
# the by-hand realtime tests then run alone, so that they measure the graph, not the suite.
test: check setup docs doctest
	$(PY) -m pytest tests -q -rs --durations=15 -m "not realtime" -n 2
	$(PY) -m pytest tests -q -rs --durations=10 -m realtime

# The numpydoc Examples of the ROS-free API, run as doctests (as python-control does). They
# are read from src/, so src/ comes first on the path (else the venv's .pth imports the
# colcon-installed copy and pytest refuses the mismatch). Only ROS-free modules: collecting
# a node module would import rclpy. pyproject's --strict-markers and 300 s timeout hold.
DOCTEST_MODULES := src/aeropend_plant/aeropend_plant/rig.py \
  src/aeropend_plant/aeropend_plant/motor.py src/aeropend_control/aeropend_control/hinf.py \
  src/aeropend_control/aeropend_control/reference.py \
  src/aeropend_control/aeropend_control/metrics.py src/aeropend_msgs_util/aeropend_msgs_util/cdr.py
doctest: $(VENV)/.installed
	PYTHONPATH=$(subst $(eval) ,:,$(addprefix src/,$(PACKAGES))) $(PY) -m pytest --doctest-modules -p no:cacheprovider -q $(DOCTEST_MODULES)

# mermaid.js from the npm registry, pinned and checked, once: the pages load it from
# _static, never from a CDN (offline reading; sphinxcontrib-mermaid would use a CDN).
MERMAID := 12.4.0
MERMAID_SHA512 := j2gvsGUFeS/53WdYLl9H5G2YtMZX9G/PlCvV3E5Pf4j5XSnK19DwazU6wki7OTcKeYKed7+qujRDLhy8NV2zBg==
MERMAID_DIR := docs/_static/mermaid
$(MERMAID_DIR)/.v$(MERMAID):
	rm -rf $(MERMAID_DIR) && mkdir -p $(MERMAID_DIR)/tmp
	cd $(MERMAID_DIR)/tmp && npm pack --silent mermaid@$(MERMAID) > /dev/null
	test "$$(openssl dgst -sha512 -binary $(MERMAID_DIR)/tmp/mermaid-$(MERMAID).tgz \
	  | base64 -w0)" = "$(MERMAID_SHA512)"
	tar -xzf $(MERMAID_DIR)/tmp/mermaid-$(MERMAID).tgz -C $(MERMAID_DIR) --strip-components=2 \
	  package/dist/mermaid.esm.min.mjs package/dist/chunks/mermaid.esm.min
	rm -rf $(MERMAID_DIR)/tmp && touch $@

# -W --keep-going: every warning, then a failure; -E: a fresh environment, so that the
# generated node page and the autodoc'd modules are read again each time.
docs: setup $(MERMAID_DIR)/.v$(MERMAID)
	$(VENV)/bin/sphinx-build -q -W --keep-going -E -b html docs docs/_build/html

# Every figure of the docs, made again by the commands the pages name (docs/figures/):
# the pi step's bag (= make demo, ~30 s), its GIF (~5 s) and figure, and the laptop sweep
# of docs/howto/sweeps-and-hosts.md (1000 Latin-hypercube draws and the 64 corners, SWEEP_S
# below). Not part of make test: the figures are committed, and a rerun rewrites them.
FIGURES := docs/figures
docs-figures: setup
	mkdir -p $(FIGURES)
	$(VENV)/bin/aeropend scenario breganon-pi-step --out out/breganon-pi-step
	$(VENV)/bin/aeropend animate out/breganon-pi-step/bag --out $(FIGURES)/pi-step.gif --fps 10
	cp out/breganon-pi-step/figure.png $(FIGURES)/breganon-pi-step.png
	rm -rf out/docs-sweep
	$(VENV)/bin/aeropend sweep --random 1000 --sampling lhs --out out/docs-sweep
	cp out/docs-sweep/sweep.png $(FIGURES)/sweep-lhs-1000.png

bench: setup
	$(VENV)/bin/aeropend bench

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log out docs/_build
