"""Numeric faces of the models: the SymPy -> CasADi bridge, the embedded build's polynomial sin/cos, the
delta's workspace and the grasp solves (below codegen, verify, derive and sim, which all use them)."""
