# The two commands of the README: `make demo` and `make test`.
# Each provisions the Debian 13 environment on first use (tools/run) and then runs.
RUN := tools/run
PYTEST := python3 -m pytest

.PHONY: demo test test-slow lint format env

demo:
	$(RUN) python3 demos/dfg_benchmark.py

test: lint
	$(RUN) $(PYTEST) -m "not slow and not mpi" tests
	$(RUN) mpirun -n 2 $(PYTEST) -q -m "mpi and not slow" tests

test-slow:
	$(RUN) $(PYTEST) -m "slow" tests

lint:
	$(RUN) ruff check .
	$(RUN) ruff format --check .

format:
	$(RUN) ruff format .
	$(RUN) ruff check --fix .

env:
	$(RUN) python3 -c "import dolfinx, numba; print('dolfinx', dolfinx.__version__, 'numba', numba.__version__)"
