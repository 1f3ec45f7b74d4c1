"""Sphinx directives of hera's documentation.

``hera-example``
    Runs its Python content at build time (one namespace per page, in order, in a scratch
    folder the build removes at its end: an example writes its files there) and shows the
    code, what it printed and, when the code leaves a matplotlib ``Figure`` in the variable
    ``fig``, that figure (PNG, drawn by this build). An exception is a build error, so a
    renamed function breaks the build, not the reader.

``hera-api``
    ``automodule`` of every module of ``hera_sym``, ``hera_gains`` and ``hera_study``.

``hera-schema KIND``
    A table of the keys of one data format, generated from the loader's own schema (so it is
    never written twice): ``aircraft``, ``tables``, ``controller``, ``scenario``,
    ``campaign``, ``training``, ``mission``, ``study``, ``figures``.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
import traceback
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

GENERATED = "_generated"  # under the source folder (not committed): the examples' figures


class HeraExample(SphinxDirective):
    """Run the content; show code, output and the figure ``fig``."""

    has_content = True
    option_spec = {"caption": directives.unchanged, "width": directives.unchanged}

    def run(self):
        env = self.env
        code = "\n".join(self.content)
        spaces = env.temp_data.setdefault("hera_namespaces", {})
        ns = spaces.setdefault(env.docname, {"__name__": f"hera_docs_{env.docname}"})
        count = env.temp_data.setdefault("hera_counts", {})
        n = count[env.docname] = count.get(env.docname, 0) + 1
        before = ns.get("fig")
        out = io.StringIO()
        if "_scratch" not in ns:
            ns["_scratch"] = tempfile.mkdtemp(prefix="hera-docs-")
            SCRATCH.append(ns["_scratch"])
        scratch = ns["_scratch"]
        cwd = os.getcwd()
        try:
            os.chdir(scratch)
            with contextlib.redirect_stdout(out):
                exec(compile(code, f"<{env.docname} example {n}>", "exec"), ns)  # noqa: S102
        except Exception:  # noqa: BLE001 -- reported as a build error with the traceback
            tb = traceback.format_exc(limit=-3)
            return [self.state.document.reporter.error(
                f"hera-example {n} of {env.docname} failed:\n{tb}", line=self.lineno)]
        finally:
            os.chdir(cwd)
        result = [nodes.literal_block(code, code, language="python")]
        printed = out.getvalue().rstrip()
        if printed:
            result.append(nodes.literal_block(printed, printed, language="text"))
        fig = ns.get("fig")
        if fig is not None and fig is not before:
            folder = Path(env.srcdir) / GENERATED
            folder.mkdir(exist_ok=True)
            name = f"{env.docname.replace('/', '-')}-{n}.png"
            fig.savefig(folder / name, dpi=90)
            depth = env.docname.count("/")
            uri = "../" * depth + f"{GENERATED}/{name}"
            img = nodes.image(uri=uri, alt=self.options.get("caption", name))
            img["width"] = self.options.get("width", "100%")
            fig_node = nodes.figure("", img)
            if "caption" in self.options:
                fig_node += nodes.caption(self.options["caption"], self.options["caption"])
            result.append(fig_node)
            env.note_dependency(__file__)
        return result


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if math.isnan(v):
            return ""
        return f"{v:g}"
    return str(v)


def _rows(kind):
    """(header, rows) of a data format's table, from the loader's own schema."""
    if kind == "aircraft":
        from hera_sym.model.data import AIRCRAFT_SCHEMA, OPTIONAL_KEYS

        return (["table", "key", "unit", "plausible range", "required"],
                [[f"[{t}]", k, r.unit, r.text, "no" if (t, k) in OPTIONAL_KEYS else "yes"]
                 for t, keys in AIRCRAFT_SCHEMA.items() for k, r in keys.items()])
    if kind == "tables":
        from hera_sym.model.data import COLUMN_RANGES, TABLE_SCHEMA

        def col(name, unit):
            r = COLUMN_RANGES.get(name)
            return f"{name} [{unit}]" + (f" in {r.text}" if r else "")

        return (["table", "file", "axes (first slowest)", "value"],
                [[n, f, "; ".join(col(a, u) for a, u in axes), col(*val)]
                 for n, (f, axes, val) in TABLE_SCHEMA.items()])
    if kind == "controller":
        from hera_sym.control.parameters import CONTROLLER

        return (["key", "unit", "admissible range", "description"],
                [[s.name, s.unit, f"[{_fmt(s.lower)}, {_fmt(s.upper)}]", s.description]
                 for s in CONTROLLER])
    if kind == "scenario":
        from hera_sym.sim import scenarios as sc

        rows = [["top level", k, ""] for k in sc.SCENARIO_KEYS]
        rows += [["[initial]", k, ""] for k in sc.INITIAL_KEYS]
        rows += [["[[phase]]", k, ""] for k in sc.PHASE_KEYS]
        rows += [["[schedule]", k, f"[{_fmt(lo)}, {_fmt(hi)}] {u}"]
                 for k, (lo, hi, u) in sc.SCHEDULE_RANGES.items()]
        return ["table", "key", "range"], rows
    if kind == "campaign":
        from hera_sym.campaigns import definition as cd

        rows = [["top level", k, ""] for k in cd.TOP_KEYS]
        rows += [["[sample]", k, f"[{_fmt(lo)}, {_fmt(hi)}] {u}; one of "
                  + ", ".join(cd.DISTRIBUTIONS)] for k, (u, lo, hi) in cd.VARIABLES.items()]
        rows += [["[observe]", k, f"[{_fmt(lo)}, {_fmt(hi)}] {u}, default {_fmt(d)}"]
                 for k, (d, lo, hi, u) in cd.OBSERVE_DEFAULTS.items()]
        return ["table", "key", "range"], rows
    if kind == "training":
        from hera_sym.optimize import tecs_tuner as tt

        rows = [["[cost]", k, f"[{_fmt(lo)}, {_fmt(hi)}] {u}"]
                for k, (u, lo, hi) in tt.COST_KEYS.items()]
        rows += [["tunable", k, "a controller parameter"] for k in tt.TUNABLE]
        return ["table", "key", "range"], rows
    if kind == "mission":
        from hera_sym.optimize.missions import MISSION_SCHEMA, OBJECTIVES

        rows = [[f"[{t}]", k, f"[{_fmt(lo)}, {_fmt(hi)}] {u}",
                 "required" if d is None else f"default {_fmt(d)}"]
                for t, keys in MISSION_SCHEMA.items() for k, (lo, hi, u, d) in keys.items()]
        rows.append(["[objective]", "kind", ", ".join(OBJECTIVES), "required"])
        return ["table", "key", "range", "default"], rows
    if kind == "study":
        from hera_study import definition as sd
        from hera_study.figures import DIFFERENTIABLE
        from hera_sym.model.plant import Aircraft
        from hera_sym.optimize.missions import load_mission

        ranges = sd.admissible_ranges(Aircraft.load(), load_mission(sd.CHAIN_DEFAULTS["mission"]))
        rows = [["top level", k, ""] for k in sd.TOP_KEYS]
        rows += [["[variables]", k, f"{', '.join(sd.CATEGORICAL_KEYS)}: controller files, "
                  "'' the dataset's" if k == "controller" else
                  f"{', '.join(sd.CONTINUOUS_KEYS)}: low and high in "
                  f"[{_fmt(ranges[k][0])}, {_fmt(ranges[k][1])}] {ranges[k][2]} (the bundled "
                  "aircraft, the default mission's fuel); levels a count or the values"]
                 for k in sd.VARIABLE_NAMES]
        rows.append(["[fixed]", ", ".join(sd.CONTINUOUS), "a value in its range"])
        rows.append(["[sample]", sd.SAMPLE_KEYS[0], ", ".join(sd.SAMPLE_KINDS)])
        rows.append(["[sample]", sd.SAMPLE_KEYS[1],
                     f"[1, {sd.MAX_DESIGNS}] designs, default {sd.DEFAULT_POINTS}"])
        rows += [["[chain]", k, f"default {v!r}"] for k, v in sd.CHAIN_DEFAULTS.items()]
        rows.append(["[constraints]", "a figure (below)",
                     f"{{ {', '.join(sd.BOUND_KEYS)} }} in the figure's unit"])
        rows.append(["[optimize]", sd.OPTIMIZE_KEYS[0], ", ".join(DIFFERENTIABLE)])
        rows.append(["[quick]", ", ".join(sd.QUICK_KEYS), "merged over the file"])
        return ["table", "key", "values"], rows
    if kind == "figures":
        from hera_study.figures import DIFFERENTIABLE, FIGURES

        return (["figure", "unit", "description", "exact gradient"],
                [[n, u, d, "yes" if n in DIFFERENTIABLE else ""]
                 for n, (u, d) in FIGURES.items()])
    raise ValueError(f"hera-schema: unknown kind {kind!r}")


def _table(header, rows):
    """A docutils table node of ``header`` and ``rows`` (text cells; the first column as
    literal text)."""
    table = nodes.table()
    group = nodes.tgroup(cols=len(header))
    table += group
    for _ in header:
        group += nodes.colspec(colwidth=1)

    def row(cells, literal_first):
        r = nodes.row()
        for k, c in enumerate(cells):
            entry = nodes.entry()
            text = str(c) if c not in (None, "") else " "
            entry += nodes.paragraph("", "", nodes.literal(text, text) if literal_first and
                                     k == 0 else nodes.Text(text))
            r += entry
        return r

    head = nodes.thead()
    head += row(header, False)
    body = nodes.tbody()
    for cells in rows:
        body += row(cells, True)
    group += head
    group += body
    return table


class HeraSchema(SphinxDirective):
    """A table of one data format's keys (see the module docstring)."""

    required_arguments = 1

    def run(self):
        try:
            header, rows = _rows(self.arguments[0])
        except Exception as err:  # noqa: BLE001 -- a build error naming the kind
            return [self.state.document.reporter.error(f"hera-schema: {err}",
                                                       line=self.lineno)]
        return [_table(header, rows)]


API_PACKAGES = ("hera_sym", "hera_gains", "hera_study")


def api_modules():
    """Every module of the three packages (their ``__main__`` and the bundled data aside), in
    the packages' layer order: what the API reference documents."""
    import importlib
    import pkgutil

    out = []
    for name in API_PACKAGES:
        pkg = importlib.import_module(name)
        out.append(name)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{name}."):
            last = info.name.rsplit(".", 1)[-1]
            if last == "__main__" or ".bundled" in info.name:
                continue
            out.append(info.name)
    return out


class HeraApi(SphinxDirective):
    """``automodule`` of every module of :data:`API_PACKAGES`, one section each."""

    def run(self):
        lines = []
        for mod in api_modules():
            lines += [mod, "-" * len(mod), "", f".. automodule:: {mod}", ""]
        container = nodes.section(ids=["api-modules"])
        nested_parse_with_titles(self.state, StringList(lines, source="hera-api"), container)
        return container.children


def _remove_scratch(app, exception):
    """At the end of the build: remove the examples' scratch folders (and what they wrote)."""
    import shutil

    for ns in (getattr(app.env, "temp_data", {}) or {}).get("hera_namespaces", {}).values():
        if "_scratch" in ns:
            shutil.rmtree(ns["_scratch"], ignore_errors=True)
    for folder in SCRATCH:
        shutil.rmtree(folder, ignore_errors=True)


SCRATCH = []  # every scratch folder the examples got (temp_data may be gone at the end)


def setup(app):
    app.connect("build-finished", _remove_scratch)
    app.add_directive("hera-api", HeraApi)
    app.add_directive("hera-example", HeraExample)
    app.add_directive("hera-schema", HeraSchema)
    return {"version": "1", "parallel_read_safe": False}
