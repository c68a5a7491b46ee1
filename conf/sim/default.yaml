# How the time loop runs (issue 13): numba (compiled, the default) or numpy (the readable reference).
# Both give the same numbers to 1e-12; numba compiles once per machine (cached beside the package).
backend: numba
