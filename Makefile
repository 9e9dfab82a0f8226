# The two commands of the README: `make demo` and `make test`.
# Each provisions the Debian 13 environment on first use (tools/run) and then runs.
RUN := tools/run
PYTEST := python3 -m pytest

.PHONY: demo demo-3d dfg study test test-slow lint format env docs

# the main demo: the 4 mL filter-clogging case (Brinkman method) on 2 cores, to t = 1 s
# (the deposit is at rest from about 0.6 s; the study runs it to 5 s)
# (run again, it refuses to replace output/demo: `make demo OVERWRITE=1` does)
demo:
	$(RUN) mpirun -n 2 fem-dem run demos/filter_clogging/brinkman_4ml.toml --out output/demo --set time.t_end=1.0 $(if $(OVERWRITE),--overwrite)

# the 3D case: the rig's 955 beads (4 mL) in the 31.4 mm deep channel, VANS, on 2 cores,
# to t = 1 s (all deposited from about 0.9 s; about 9 minutes here)
demo-3d:
	$(RUN) mpirun -n 2 fem-dem run demos/filter_clogging/3d/vans_4ml.toml --out output/demo-3d --set time.t_end=1.0 $(if $(OVERWRITE),--overwrite)

# the DFG 2D-1 benchmark (the fluid solver's validation)
dfg:
	$(RUN) python3 demos/dfg_benchmark.py

# the filter-clogging study: the eight cases, the friction runs, the mesh study (hours)
study:
	$(RUN) python3 demos/filter_clogging/study.py

test: lint
	$(RUN) $(PYTEST) -m "not slow and not mpi" tests
	$(RUN) mpirun -n 2 $(PYTEST) -q -m "mpi and not slow" tests

test-slow:
	$(RUN) $(PYTEST) -m "slow and not mpi" tests
	$(RUN) mpirun -n 2 $(PYTEST) -q -m "mpi and slow" tests

# the generated documentation pages (the case-key reference from the schema)
docs:
	$(RUN) python3 -m fem_dem.case_reference --write

lint:
	$(RUN) ruff check .
	$(RUN) ruff format --check .

format:
	$(RUN) ruff format .
	$(RUN) ruff check --fix .

env:
	$(RUN) python3 -c "import dolfinx, numba; print('dolfinx', dolfinx.__version__, 'numba', numba.__version__)"
