"""Harnesses the tests and the benchmarks share (nothing in the toolkit itself imports them).

- :mod:`.host`: the generated host C built with the system compiler and called through ctypes;
- :mod:`.c_interp`: the Arduino kernels' straight-line C run statement by statement in Python;
- :mod:`.numpy_ops`: the plant's operations on NumPy arrays (the plain-Python baseline).
"""
