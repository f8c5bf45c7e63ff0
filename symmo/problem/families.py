"""The term and constraint families: every concrete class registers itself by its ``family``.

A class that sets ``family`` in its own body is a family: :class:`Registered` enters it in its
kind's table when the class is defined (``Term.families``, ``Constraint.families``). Its record
(``to_spec()``) names its constructor's arguments, so :meth:`Registered.from_spec` reads it
back by those names, once for every family; the few whose record says it otherwise (a
serialized function, the bodies inside a map) define their own ``from_spec``. The tests
rebuild every family from its record.
:mod:`symmo.io.spec` reads problems back through these tables only, and the family list of
``docs/spec-schema.md`` is generated from them (:func:`write_schema`, run by
``docs/generate_schema.py``), so adding a family
touches its module, its tests and its doc page, nothing else. :func:`load_families` imports
every module of the ``symmo.terms`` and ``symmo.constraints`` packages, so a family is found
even where a package does not re-export it.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

#: The packages whose modules hold the families.
PACKAGES = ("symmo.terms", "symmo.constraints")
#: The page whose family tables :func:`write_schema` generates, between the markers
#: ``<!-- families:term -->`` and ``<!-- /families:term -->`` (and ``constraint``).
SCHEMA_PAGE = Path("docs/spec-schema.md")
#: kind name ("term", "constraint") -> its base class, entered when the base is defined.
KINDS: dict[str, type] = {}


class Registered:
    """Mixin of the term and constraint bases: subclasses that set ``family`` register there.

    A kind's base sets both ``family`` (its kind's name) and ``families`` (its table) in its
    own body, and is not itself a family. A family name another class has is refused
    (``TypeError``) when the class is defined.
    """

    family: str
    families: dict

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "families" in cls.__dict__:  # a kind's base
            KINDS[cls.family] = cls
            return
        if "family" not in cls.__dict__:
            return
        known = cls.families.get(cls.family)
        if known is not None and (known.__module__, known.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(
                f"{cls.__module__}.{cls.__qualname__}: family {cls.family!r} is "
                f"{known.__module__}.{known.__qualname__}'s already; give it another name."
            )
        cls.families[cls.family] = cls

    @classmethod
    def from_spec(cls, spec: dict, read):
        """The instance ``spec`` records (``to_spec()``): each constructor argument read by its name.

        ``read`` (:class:`symmo.io.spec.SpecReader`) gives each argument's value,
        ``read.argument(name, spec)``: the robot, the task map of ``map``, a shape, or the
        record's entry of that name; an argument the record leaves out keeps its default.

        Raises:
            KeyError: a required argument the record does not hold (a malformed record).
        """
        arguments = {}
        for name, p in list(inspect.signature(cls.__init__).parameters.items())[1:]:
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            value = read.argument(name, spec)
            if value is read.MISSING:
                if p.default is p.empty:
                    raise KeyError(name)
                continue
            arguments[name] = value
        return cls(**arguments)


@functools.cache
def load_families() -> None:
    """Import every module of :data:`PACKAGES` (once), so that each family has registered itself."""
    for name in PACKAGES:
        package = importlib.import_module(name)
        for info in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{name}.{info.name}")


def schema_table(base) -> str:
    """The markdown table of symmo's ``base`` families: name, class, runtime parameters, first doc line."""
    load_families()
    rows = ["| family | class | runtime parameters | what |", "| --- | --- | --- | --- |"]
    for family in sorted(base.families):
        cls = base.families[family]
        if not cls.__module__.startswith("symmo."):
            continue  # a user's (or a test's) own family
        fields = ", ".join(f"`{f}`" for f in cls.parameter_fields) or "-"
        doc = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ")
        doc = doc.replace(":math:", "").replace("``", "`").replace("\\|", "|").replace("|", "\\|")
        rows.append(f"| `{family}` | `{cls.__module__}.{cls.__qualname__}` | {fields} | {doc} |")
    return "\n".join(rows) + "\n"


def schema_text(page: str) -> str:
    """``page`` with its family tables (between the markers) generated from the registry."""
    load_families()
    for kind, base in KINDS.items():
        begin, end = f"<!-- families:{kind} -->", f"<!-- /families:{kind} -->"
        if begin not in page or end not in page:
            raise ValueError(f"the schema page has no {begin} ... {end} markers")
        page = re.sub(
            re.escape(begin) + r".*?" + re.escape(end),
            lambda _m, b=begin, e=end, base=base: f"{b}\n{schema_table(base)}{e}",
            page,
            flags=re.DOTALL,
        )
    return page


def write_schema(path=SCHEMA_PAGE) -> bool:
    """Regenerate the family tables of the schema page ``path`` in place; True if it changed."""
    from symmo.io.output import write_text_atomic

    path = Path(path)
    old = path.read_text()
    new = schema_text(old)
    if new != old:
        write_text_atomic(path, new)
    return new != old
