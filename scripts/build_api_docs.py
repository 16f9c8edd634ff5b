"""Build the API reference (HTML) from the docstrings with pdoc, warnings as errors.

pdoc because it needs no configuration (it reads the package's ``__all__`` and numpydoc
sections as they are), renders plain HTML with no build system around it, and depends
only on Jinja2, Pygments and MarkupSafe; mkdocs + mkdocstrings would add a site
configuration and a theme for the same result.

    python scripts/build_api_docs.py [--out docs/api]
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import warnings
from pathlib import Path

import pdoc
import pdoc.extract
import pdoc.render

#: The documented package: it and every module under it (pdoc shows each module's
#: ``__all__``; a package's ``__all__`` lists names, not submodules, so they are walked).
PACKAGE = "qcar_mj"


def modules(package: str = PACKAGE) -> list[str]:
    """Module specifications for pdoc that reach ``package`` and all its modules once:
    a module that pdoc already walks from an earlier specification is not repeated."""
    root = importlib.import_module(package)
    found = [m.name for m in pkgutil.walk_packages(root.__path__, prefix=package + ".")]
    specs: list[str] = []
    covered: set[str] = set()
    for name in [package, *sorted(found)]:
        if name not in covered:
            specs.append(name)
            covered.update(pdoc.extract.walk_specs([name]))
    return specs


def _namedtuple_constructors_in_their_modules(names: list[str]) -> None:
    """A `typing.NamedTuple`'s generated ``__new__`` belongs to a synthetic module
    (``namedtuple_<Name>``), so pdoc cannot resolve its string annotations
    (``from __future__ import annotations``: ``"np.ndarray"``) and warns; pointing it at
    the class's module lets pdoc read them where they are written. Only for the build."""
    for name in names:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if (isinstance(value, type) and issubclass(value, tuple)
                    and hasattr(value, "_fields") and value.__module__ == name):
                value.__new__.__module__ = name


class DocsWarning(RuntimeError):
    """pdoc warned while building the reference (the messages, one per line)."""


def build_api_docs(out_dir: Path, specs: list[str] | None = None) -> list[Path]:
    """Write the HTML reference of `PACKAGE` into ``out_dir``; any warning raised by pdoc
    (a name in ``__all__`` that is not there, a module that fails to import, a
    docstring it cannot parse) is an error. ``specs``: pdoc's module specifications,
    every module of `PACKAGE` when None (the tests build one module to check that a
    warning fails). Returns the pages written."""
    pdoc.render.configure(docformat="numpy", show_source=False, search=True)
    specs = modules() if specs is None else specs
    _namedtuple_constructors_in_their_modules(
        [m.name for m in pkgutil.walk_packages(importlib.import_module(PACKAGE).__path__,
                                               prefix=PACKAGE + ".")])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*specs, output_directory=out_dir)
    messages = sorted({str(w.message) for w in caught})
    if messages:
        raise DocsWarning(f"pdoc warned {len(messages)} times:\n" + "\n".join(messages))
    return sorted(out_dir.rglob("*.html"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parents[1] / "docs" / "api")
    args = parser.parse_args()
    pages = build_api_docs(args.out)
    print(f"{len(pages)} pages in {args.out}")


if __name__ == "__main__":
    main()
