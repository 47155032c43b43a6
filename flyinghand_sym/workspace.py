"""The delta's workspace for users of the Python API (``from flyinghand_sym.workspace import Delta``):
the same objects as :mod:`flyinghand_sym.numeric.workspace`, where they live. Nothing in the package
imports this module; it is a face, as the command line is."""

from .numeric.workspace import (
    Delta,
    UnreachableError,
    Workspace,
    require_workspace,
    sample_workspace,
)

__all__ = ["Delta", "UnreachableError", "Workspace", "require_workspace", "sample_workspace"]
