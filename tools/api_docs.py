"""Build quadsim's API reference with pdoc, and check it (``make api``; docs/api.md).

    python tools/api_docs.py [--out out/api]

The reference documents the public API only: the module ``quadsim`` (the names of
``quadsim.__all__``) and the documented entry points ``quadsim.control`` (what a user's own
controller is written with) and ``quadsim.envs`` (the Gymnasium environments, which need the
``rl`` extra). The build fails, writing the reason on
stderr and exiting 1, when

- pdoc warns (a name of ``__all__`` that does not resolve, a docstring it cannot parse,
  ...): every warning is an error;
- a public name, or a public method or property of a public class, has no docstring of
  its own (a dataclass's generated ``Name(field=...)`` signature is not a docstring);
- reStructuredText markup is left in a page: pdoc does not read Sphinx roles, so they are
  rewritten to plain references first (``:func:`~a.b.c``` -> ```a.b.c```, which pdoc links
  where it documents the name; a literal block's ``::`` becomes ``:``), and a role that
  survives is a typo; nor does pdoc convert a double-backtick literal split over two lines;
- an internal link (an ``href`` to a local ``.html`` file, with or without a
  ``#anchor``) of a generated page points at no file or no anchor.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import inspect
import re
import sys
import warnings
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

#: The modules the reference documents: the package and its documented entry points.
MODULES = ("quadsim", "quadsim.control", "quadsim.envs")

#: A Sphinx cross-reference role as the docstrings write them (``:class:`~x.Y```).
ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|data|attr|exc|obj|const):`~?([^`]+)`")

#: The end of a paragraph that introduces a literal block in reStructuredText (``Example::``).
LITERAL_MARKER = re.compile(r"(?m)(\S)?[ \t]*::$")

#: What is left of a role, or of an inline literal pdoc did not convert (one that spans two
#: lines of its docstring), in a rendered page.
LEFTOVER = re.compile(r":(?:py:)?[a-z]+:(?:<code>|`)|``")


def without_roles(docstring: str) -> str:
    """``docstring`` with each Sphinx role turned into a Markdown code span of its target,
    and each ``::`` that introduces a literal block into ``:`` (Markdown needs none)."""
    text = ROLE.sub(lambda match: f"`{match.group(1)}`", docstring)
    return LITERAL_MARKER.sub(lambda match: f"{match.group(1)}:" if match.group(1) else "", text)


def load_modules() -> dict:
    """Import the documented modules, each public name resolved.

    ``quadsim`` imports its names on first use (its ``__getattr__``); pdoc reads a
    module's ``__dict__``, so every name is looked up once here first.
    """
    modules = {}
    for name in MODULES:
        module = importlib.import_module(name)
        for public in module.__all__:
            getattr(module, public)
        modules[name] = module
    return modules


def _generated_doc(obj) -> bool:
    """True for a dataclass's or named tuple's docstring that Python wrote (its signature)."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
    if not doc or not doc.strip():
        return True
    generated = dataclasses.is_dataclass(obj) or (inspect.isclass(obj) and hasattr(obj, "_fields"))
    return generated and doc.startswith(f"{obj.__name__}(")


def _comment_docstring(name: str, value) -> str:
    """The ``#:`` comment above the assignment of a re-exported constant, in a module
    that defines it (quadsim documents constants with Sphinx's ``#:``, which pdoc
    does not read)."""
    for module_name, module in sorted(sys.modules.items()):
        if not module_name.startswith("quadsim.") or vars(module).get(name) is not value:
            continue
        lines = inspect.getsource(module).splitlines()
        for node in ast.parse("\n".join(lines)).body:
            targets = getattr(node, "targets", None) or [getattr(node, "target", None)]
            if any(isinstance(target, ast.Name) and target.id == name for target in targets):
                comment = []
                row = node.lineno - 2
                while row >= 0 and lines[row].lstrip().startswith("#:"):
                    comment.insert(0, lines[row].lstrip()[2:].strip())
                    row -= 1
                if comment:
                    return " ".join(comment)
    return ""


def undocumented(documented: dict) -> list[str]:
    """Public names, and public methods and properties of public classes, without a docstring.

    A re-exported constant without a docstring takes its ``#:`` comment from the
    module that defines it (:func:`_comment_docstring`); it is filled in here.
    """
    import pdoc.doc

    missing = []
    for module in documented.values():
        for name in module.obj.__all__:
            member = module.members[name]
            if isinstance(member, pdoc.doc.Variable) and not member.docstring.strip():
                member.docstring = _comment_docstring(name, member.default_value)
            generated = isinstance(member, pdoc.doc.Class) and _generated_doc(member.obj)
            if generated or not member.docstring.strip():
                missing.append(f"{module.modulename}.{name}")
            if isinstance(member, pdoc.doc.Class):
                missing += _undocumented_methods(module.modulename, member)
    return missing


def _undocumented_methods(module_name: str, cls) -> list[str]:
    """Public methods and properties that ``cls`` itself defines and that lack a docstring."""
    import pdoc.doc

    missing = []
    for member in cls.own_members:
        if member.name.startswith("_"):
            continue
        own = member.name in vars(cls.obj)
        kind = isinstance(member, pdoc.doc.Function) or isinstance(
            vars(cls.obj).get(member.name), property
        )
        if own and kind and not member.docstring.strip():
            missing.append(f"{module_name}.{member.qualname}")
    return missing


class _Links(HTMLParser):
    """The ids a page defines and the hrefs it holds."""

    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()
        self.hrefs: list[str] = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if key in ("id", "name") and value:
                self.ids.add(value)
            elif key == "href" and value is not None:
                self.hrefs.append(value)


def broken_links(out: Path) -> list[str]:
    """Every internal link of the pages under ``out`` whose file or anchor is missing."""
    pages = {}
    for page in sorted(out.rglob("*.html")):
        parser = _Links()
        parser.feed(page.read_text(encoding="utf-8"))
        pages[page.resolve()] = parser
    broken = []
    for page, parser in pages.items():
        for href in parser.hrefs:
            parts = urlsplit(href)
            if parts.scheme or parts.netloc or href.startswith("//"):
                continue  # external: not this check's business
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.suffix != ".html" and not parts.fragment:
                if not target.exists():
                    broken.append(f"{page.relative_to(out.resolve())}: {href}: no such file")
                continue
            if target not in pages:
                broken.append(f"{page.relative_to(out.resolve())}: {href}: no such page")
            elif parts.fragment and unquote(parts.fragment) not in pages[target].ids:
                broken.append(f"{page.relative_to(out.resolve())}: {href}: no such anchor")
    return broken


def leftover_markup(out: Path) -> list[str]:
    """Each place, with what follows it, where a page shows a Sphinx role or ``x`` as text."""
    found = []
    for page in sorted(out.rglob("*.html")):
        text = page.read_text(encoding="utf-8")
        for match in LEFTOVER.finditer(text):
            found.append(f"{page.relative_to(out)}: {text[match.start() : match.end() + 60]}")
    return found


def build(out: Path) -> list[str]:
    """Write the reference into ``out``; return the problems found (empty: it is good).

    Parameters
    ----------
    out : Path
        Folder for the pages (``quadsim.html``, ``quadsim/envs.html``, ``index.html``,
        ``search.js``); created if absent. Files from an earlier build are replaced.

    Returns
    -------
    list of str
        One line per problem: pdoc's warnings, undocumented names, leftover roles and
        broken internal links.
    """
    import pdoc.doc
    import pdoc.docstrings
    import pdoc.render

    problems = []
    convert = pdoc.docstrings.convert
    load_modules()  # a warning of quadsim's own imports (its cache place) is not pdoc's
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.render.configure(docformat="numpy", show_source=False)
        # pdoc has no hook for roles: its one converter is wrapped for this build only.
        pdoc.docstrings.convert = lambda text, *args: convert(without_roles(text), *args)
        try:
            documented = {name: pdoc.doc.Module.from_name(name) for name in MODULES}
            problems += [f"no docstring: {name}" for name in undocumented(documented)]
            out.mkdir(parents=True, exist_ok=True)
            for module in documented.values():
                page = out / f"{module.fullname.replace('.', '/')}.html"
                page.parent.mkdir(parents=True, exist_ok=True)
                page.write_text(pdoc.render.html_module(module, documented), encoding="utf-8")
            (out / "index.html").write_text(pdoc.render.html_index(documented), "utf-8")
            (out / "search.js").write_text(pdoc.render.search_index(documented), "utf-8")
        finally:
            pdoc.docstrings.convert = convert
    problems += [f"pdoc warning: {warning.message}" for warning in caught]
    problems += [f"reST markup left: {text}" for text in leftover_markup(out)]
    problems += [f"broken link: {link}" for link in broken_links(out)]
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/api"), help="output folder")
    args = parser.parse_args(argv)
    problems = build(args.out)
    for problem in problems:
        print(f"api_docs: {problem}", file=sys.stderr)
    if problems:
        print(f"api_docs: {len(problems)} problem(s); reference in {args.out}", file=sys.stderr)
        return 1
    print(f"api_docs: {args.out / 'quadsim.html'} ({', '.join(MODULES)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
