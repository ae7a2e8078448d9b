# Quick start: `make demo` and `make test` each bootstrap .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test install clean

# constraints.txt pins the versions the committed results were measured with (a newer
# OpenCV or scikit-learn trains another recognizer: README, "Reproducing the numbers").
$(STAMP): pyproject.toml constraints.txt
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -c constraints.txt -e ".[test,dask]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(PY) examples/recognition_diagram.py --platform-angle 90 --seed 3 --out runs/demo

# The suite on TEST_WORKERS processes (pytest-xdist), one test file per process at a time
# (--dist loadfile: a module's fixtures, e.g. a trained recognizer, are built once).
TEST_WORKERS ?= 2

test: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

clean:
	rm -rf $(VENV) runs build *.egg-info
