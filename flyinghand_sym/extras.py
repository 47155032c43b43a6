"""The optional extras: what each heavy dependency serves, and one error naming what to install.

The toolkit's core (the models, codegen, verify and the simulation) needs none of these. A command that
needs one imports it through :func:`require`, which raises :class:`ExtraMissing` (one line, exit 2) naming
the extra to install:

===========  ================================  ==========================================
extra        packages                          for
===========  ================================  ==========================================
campaign     distributed (Dask), pyarrow,      ``flyinghand campaign``: the runs on Dask, their
             SALib                             Parquet record, the global sensitivity
link         pyserial                          ``flyinghand link``: the serial port
logs         mcap, mcap-ros2-support           ``--mcap``: the logs as MCAP with ROS 2 schemas
mujoco       mujoco                            ``flyinghand export-mjcf --check``
notebooks    ipywidgets, jupytext, nbclient,   the gain-tuning notebooks (tomlkit: their gains
             ipykernel, tomlkit                written into a parameter file, the rest kept)
===========  ================================  ==========================================
"""

from __future__ import annotations

import importlib

from .params import FlyingHandError

# module -> (the extra that installs it, its PyPI name)
EXTRAS = {
    "dask": ("campaign", "distributed"),
    "distributed": ("campaign", "distributed"),
    "pyarrow": ("campaign", "pyarrow"),
    "SALib": ("campaign", "SALib"),
    "serial": ("link", "pyserial"),
    "mcap": ("logs", "mcap"),
    "mcap_ros2": ("logs", "mcap-ros2-support"),
    "mujoco": ("mujoco", "mujoco"),
    "tomlkit": ("notebooks", "tomlkit"),
}


class ExtraMissing(FlyingHandError):
    """An optional dependency a command needs is not installed: exit 2."""

    exit_code = 2


def require(module: str, what: str):
    """Import ``module`` (a dotted name), or raise ExtraMissing naming the extra that installs it.

    Parameters
    ----------
    module : str
        The module, e.g. ``"pyarrow.parquet"``.
    what : str
        What needs it, for the message ("campaigns", "the serial link").

    Returns
    -------
    module
        The imported module.
    """
    top = module.split(".")[0]
    try:
        return importlib.import_module(module)
    except ImportError as e:
        if e.name is not None and e.name.split(".")[0] != top:
            raise  # the module is there, something it imports is broken: not a missing extra
        extra, package = EXTRAS.get(top, (None, top))
        how = f"pip install 'flyinghand_sym[{extra}]' (or pip install {package})" if extra else f"pip install {package}"
        raise ExtraMissing(f"{what} need{'s' if not what.endswith('s') else ''} {package}, which is not installed: "
                           f"{how}") from None
