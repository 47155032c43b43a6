"""Templates: every generated artifact's text is a Jinja2 template rendered from a typed context.

A room that generates text keeps its templates in its own ``templates/`` folder (``codegen/templates``,
``derive/templates``) and renders them through :func:`renderer`. The context is a frozen dataclass: its
fields are the template's names, so a template asking for a name its context lacks fails at once
(``StrictUndefined``), and a context's fields say what the template reads.

The environment keeps the template's text byte for byte: no HTML escaping, the trailing newline kept,
no block trimming. Two filters serve the numbers: ``fmt(spec)`` is Python's ``format(value, spec)``
(``{{ rate | fmt("g") }}``), ``pyrepr`` is ``repr``.
"""

from __future__ import annotations

import builtins
import dataclasses
import functools
from collections.abc import Callable

_GLOBALS = {name: getattr(builtins, name) for name in
            ("abs", "enumerate", "float", "int", "len", "list", "max", "min", "round", "sorted", "str", "sum",
             "tuple", "zip")}


def _environment(room: str, filters: dict):
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("flyinghand_sym", f"{room}/templates"),
                             autoescape=False, keep_trailing_newline=True, undefined=jinja2.StrictUndefined)
    env.filters["fmt"] = format
    env.filters["pyrepr"] = repr
    env.filters.update(filters)
    env.globals.update(_GLOBALS)
    return env


def context_dict(context) -> dict:
    """The names a template sees: a dataclass's fields (not deep-copied: each is the object itself).

    Parameters
    ----------
    context : dataclass instance
        The typed context.

    Returns
    -------
    dict
        Field name -> value.
    """
    if not dataclasses.is_dataclass(context) or isinstance(context, type):
        raise TypeError(f"a template's context is a dataclass instance, not {type(context).__name__}")
    return {f.name: getattr(context, f.name) for f in dataclasses.fields(context)}


def renderer(room: str, filters: dict | None = None) -> Callable[[str, object], str]:
    """The render function of a room's templates (``<room>/templates/``); its environment is made on the
    first render.

    Parameters
    ----------
    room : str
        The room's folder under the package, e.g. ``"codegen"`` or ``"derive"``.
    filters : dict of str to callable, optional
        The room's own filters, beside ``fmt`` and ``pyrepr``.

    Returns
    -------
    callable
        ``render(name, context) -> str``: the template ``name`` (a path under the room's ``templates/``)
        rendered from ``context`` (a dataclass instance).
    """

    env = functools.cache(lambda: _environment(room, dict(filters or {})))

    def render(name: str, context) -> str:
        return env().get_template(name).render(context_dict(context))

    return render


def template_source(room: str, name: str) -> str:
    """A template's own text (what ships in the package).

    Parameters
    ----------
    room : str
        The room's folder under the package.
    name : str
        The template's path under its ``templates/``.

    Returns
    -------
    str
        The text.
    """
    from importlib import resources

    return resources.files("flyinghand_sym").joinpath(f"{room}/templates/{name}").read_text()
