"""Every public function and class of the package carries a numpydoc docstring (the check python-control's
``docstrings_test.py`` makes): a summary, a ``Parameters`` section naming every parameter of the
signature and nothing else, and a ``Returns`` (or ``Yields``) section unless the function returns None.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

import flyinghand_sym

SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}\n", re.M)


def _public_objects():
    for m in pkgutil.walk_packages(flyinghand_sym.__path__, "flyinghand_sym."):
        mod = importlib.import_module(m.name)
        names = getattr(mod, "__all__", None)
        for name, obj in vars(mod).items():
            if name.startswith("_") or (names is not None and name not in names and not _defined_in(obj, mod)):
                continue
            if not _defined_in(obj, mod):
                continue
            if inspect.isclass(obj) or callable(obj) and inspect.isfunction(inspect.unwrap(obj)):
                yield f"{m.name}.{name}", obj


def _defined_in(obj, mod) -> bool:
    target = inspect.unwrap(obj) if callable(obj) else obj
    return getattr(target, "__module__", None) == mod.__name__


def _sections(doc: str) -> dict:
    out, parts = {}, SECTION.split(doc)
    for title, body in zip(parts[1::2], parts[2::2]):
        out[title.strip()] = body
    return out


def _documented_names(body: str) -> set:
    """Names of a Parameters section: the lines ``name : type`` (also ``a, b : type``, ``*args``)."""
    names = set()
    for line in body.splitlines():
        if line and not line.startswith(" "):
            head = line.split(" : ")[0].strip()
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


OBJECTS = dict(_public_objects())


def test_the_check_sees_the_package():
    assert len(OBJECTS) > 200
    assert "flyinghand_sym.models.delta.delta_ik" in OBJECTS  # lru_cache-wrapped model builders count


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_numpydoc(name):
    obj = OBJECTS[name]
    doc = inspect.getdoc(obj)
    assert doc, f"{name}: no docstring"
    if inspect.isclass(obj):
        own = obj.__dict__.get("__doc__") or ""
        assert own.strip() and not own.startswith(f"{obj.__name__}("), f"{name}: no docstring (a dataclass's " \
            "generated signature does not count)"
        return
    fn = inspect.unwrap(obj)
    sig = inspect.signature(fn)
    params = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")]
    sec = _sections(doc)
    if params:
        assert "Parameters" in sec, f"{name}: no Parameters section for {params}"
        documented = _documented_names(sec["Parameters"])
        missing = [p for p in params if p not in documented]
        extra = sorted(documented - set(params))
        assert not missing, f"{name}: parameters not documented: {missing}"
        assert not extra, f"{name}: documented but not in the signature: {extra}"
    returns_none = sig.return_annotation in (None, "None")
    if not returns_none:
        assert "Returns" in sec or "Yields" in sec, f"{name}: no Returns section (annotate -> None if it returns none)"
