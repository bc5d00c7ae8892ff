"""The documentation's reference pages, generated from the code when the site builds (mkdocs-gen-files).

Writes ``reference/cli.md`` (the argparse parser of :mod:`tisearch.cli`, every subcommand),
``reference/settings.md`` (every scenario setting, from
:func:`tisearch.config.settings.settings_reference`), ``reference/outputs.md`` (the variables of
every NetCDF tisearch writes, read from the ``xr.Dataset(...)`` literals of the code that writes
them), and fills the placeholders of three hand-written pages: the equation table of
``explanation/model.md`` (every function whose docstring's first line starts ``Eq. N:``) and the
benchmark tables of ``explanation/performance.md`` and ``explanation/validation.md`` (from
``benchmarks/records.py``). Run by ``mkdocs build``; ``python docs/gen_pages.py`` prints the pages.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

EQUATION_DIRS = ("kernels", "tisearch")
OUTPUT_DIRS = ("tisearch",)
RECORDS = ROOT / "benchmarks" / "records.py"
EQ_RE = re.compile(r"^Eq\.\s*(\d+)([a-z]?)\s*[:']")

# The file each writer makes, for the outputs page's headings ("module:function" -> files);
# a writer not named here still appears, under its module and function.
OUTPUT_FILES = {
    "tisearch.outputs.results:build_dataset": "results.nc (`run`)",
    "tisearch.outputs.trajectories:trajectory_dataset":
        "targets.nc, aircraft.nc (`run`); the points' trajectory file (`drift --points`)",
    "tisearch.jobs.drift:drift_scenario": "density.nc (`drift SCENARIO`)",
    "tisearch.jobs.sweep:run_sweep": "sweep.nc (`sweep`)",
    "tisearch.outputs.plan_export:write_probability": "probability.nc (`plan`)",
    "tisearch.ocean.mixing:mixing_dataset": "mixing.nc (`mixing`)",
}

# What the Dataset literal cannot show: dimensions and variables the writer adds at run time.
OUTPUT_NOTES = {
    "tisearch.jobs.sweep:run_sweep": "*dims* are the swept keys, one dimension each, in the order given; each is a "
    "coordinate with the key's unit and its dotted name in the attribute `tisearch_key`.",
    "tisearch.outputs.trajectories:trajectory_dataset": "OpenDrift's trajectory layout (`featureType = "
    "\"trajectory\"`), which trajan reads. Along `trajectory` the run's files add `realization` and `target` "
    "(targets.nc) or `strategy`, `realization` and `agent` (aircraft.nc).",
}


def _cell(text) -> str:
    """Text fit for one Markdown table cell."""
    s = " ".join(str(text).split())
    return s.replace("|", "\\|") if s else " "


def _code(text) -> str:
    s = str(text)
    return f"`{s}`" if s and "`" not in s else _cell(s)


# ---------------------------------------------------------------------------------------------
# The command line
# ---------------------------------------------------------------------------------------------
def _subparsers(p: argparse.ArgumentParser):
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            for name, sp in a.choices.items():
                yield name, helps.get(name, ""), sp


def _option_rows(p: argparse.ArgumentParser) -> list[str]:
    rows = []
    for a in p._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if a.option_strings:
            name = ", ".join(a.option_strings)
            if a.nargs != 0:
                name += " " + (a.metavar or a.dest.upper())
        else:
            name = a.metavar or a.dest.upper()
        if a.choices:
            kind = " \\| ".join(str(c) for c in a.choices)
        elif a.nargs == 0:
            kind = "flag"
        else:
            kind = getattr(a.type, "__name__", "str") if a.type else "str"
        required = a.required or (not a.option_strings and a.nargs not in ("?", "*"))
        default = "required" if required else ("" if a.default in (None, argparse.SUPPRESS, False) else a.default)
        if isinstance(default, list):
            default = ", ".join(map(str, default)) or ""
        shown = _code(default) if default != "" else " "
        rows.append(f"| {_code(name)} | {_cell(kind)} | {shown} | {_cell(a.help or '')} |")
    return rows


def _exclusive_notes(p: argparse.ArgumentParser) -> list[str]:
    out = []
    for g in p._mutually_exclusive_groups:
        names = [a.option_strings[0] for a in g._group_actions if a.option_strings]
        if len(names) > 1:
            out.append("Mutually exclusive: " + ", ".join(f"`{n}`" for n in names) + ".")
    return out


def cli_page() -> str:
    from tisearch import cli

    root = cli.parser()
    lines = ["# Command line", "",
             "Generated from the parser in `tisearch/cli.py` when this site is built. Every command is",
             "`python -m tisearch COMMAND` (or the `tisearch` script the package installs), and",
             "`python -m tisearch COMMAND --help` prints the same options.", "",
             f"{root.description}", "",
             "| command | what it does |", "|---|---|"]
    commands = []

    def walk(p, prefix):
        for name, help_, sp in _subparsers(p):
            full = f"{prefix} {name}".strip()
            commands.append((full, help_, sp))
            walk(sp, full)

    walk(root, "")
    for full, help_, _ in commands:
        lines.append(f"| [`{full}`](#{full.replace(' ', '-')}) | {_cell(help_)} |")
    for full, help_, sp in commands:
        lines += ["", f"## {full}", "", "```text", sp.format_usage().strip().replace("usage: ", ""), "```", ""]
        if help_:
            lines += [help_[0].upper() + help_[1:] + ".", ""]
        rows = _option_rows(sp)
        if rows:
            lines += ["| argument | type | default | meaning |", "|---|---|---|---|", *rows, ""]
        lines += [*_exclusive_notes(sp)]
        if not rows and not any(True for _ in _subparsers(sp)):
            lines += ["No arguments.", ""]
    lines += ["", "Exit status: 0 done; 2 bad input (one line naming the file, the field and what was expected);",
              "3 a numerical failure (NaN or infinity in the simulation); 130 interrupted (finished batches kept).", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Scenario settings
# ---------------------------------------------------------------------------------------------
ARRAY_SECTIONS = ("reported_areas", "aircraft", "forcing", "hypotheses", "hypotheses.finds",
                  "hypotheses.transitions")  # arrays of tables: [[aircraft]]


def settings_page() -> str:
    from tisearch.config.settings import settings_reference

    rows = settings_reference()
    lines = ["# Scenario settings", "",
             "Every setting of a scenario file, generated from the schema's declarations "
             "(`tisearch/config/scenario.py`) when this site is built. A key is written `[section] name = value`",
             "in a scenario's TOML, or `section.name=value` on the command line of `sweep --set`;",
             "`python -m tisearch show SCENARIO` prints the resolved values of a scenario with their units.", "",
             "Units are in the key names where they matter (`speed_kmh`, `radius_m`, `step_s`).",
             "Unknown keys, wrong types and values outside their check are errors naming the file and the key.", ""]
    sections: dict[str, list[dict]] = {}
    for r in rows:
        sections.setdefault(str(r["section"]), []).append(r)
    for section, rs in sections.items():
        title = f"[[{section}]]" if section in ARRAY_SECTIONS else f"[{section}]"
        lines += [f"## `{title}`" if section else "## Top-level keys", "",
                  "| key | type | unit | default | check | meaning |", "|---|---|---|---|---|---|"]
        for r in rs:
            d = str(r.get("default", ""))
            shown = _cell(d) if d.startswith("(") and d.endswith(")") else _code(d)
            lines.append(f"| `{_cell(r['name'])}` | {_cell(r.get('type', ''))} | {_cell(r.get('unit', ''))} | "
                         f"{shown} | {_cell(r.get('check') or '')} | {_cell(r.get('doc', ''))} |")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Output files: the xr.Dataset(...) literals of the writers
# ---------------------------------------------------------------------------------------------
def _const_str(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _dims(node) -> str:
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return ", ".join(p for p in (_dims(node.left), _dims(node.right)) if p)
    if isinstance(node, ast.Name):
        return f"*{node.id}*"
    if isinstance(node, ast.Tuple):
        names = [_const_str(e) or ast.unparse(e) for e in node.elts]
        return ", ".join(names) if names else "(scalar)"
    if _const_str(node) is not None:
        return _const_str(node)
    return ast.unparse(node)


def _attrs(node) -> dict:
    if not isinstance(node, ast.Dict):
        return {}
    out = {}
    for k, v in zip(node.keys, node.values, strict=True):
        key = _const_str(k) if k is not None else None
        if key is None:
            continue
        if _const_str(v) is not None:
            out[key] = _const_str(v)
        elif isinstance(v, ast.JoinedStr):
            out[key] = "".join(p.value if isinstance(p, ast.Constant) else "…" for p in v.values)
    return out


def _resolve_names(node, fn):
    """``node`` with each name bound to a tuple or a sum of tuples in ``fn`` replaced by its value."""
    bound = {}
    for a in ast.walk(fn):
        if isinstance(a, ast.Assign) and len(a.targets) == 1 and isinstance(a.targets[0], ast.Name):
            if isinstance(a.value, (ast.Tuple, ast.BinOp)):
                bound[a.targets[0].id] = a.value

    def sub(n, depth=0):
        if isinstance(n, ast.Name) and n.id in bound and depth < 4:
            return sub(bound[n.id], depth + 1)
        if isinstance(n, ast.BinOp):
            return ast.BinOp(sub(n.left, depth), n.op, sub(n.right, depth))
        return n

    return sub(node)


def _variables(node, fn=None) -> list[tuple[str, str, dict]]:
    out = []
    if not isinstance(node, ast.Dict):
        return out
    for k, v in zip(node.keys, node.values, strict=True):
        name = _const_str(k) if k is not None else None
        if name is None or not isinstance(v, ast.Tuple) or not v.elts:
            continue
        attrs = _attrs(v.elts[-1]) if len(v.elts) >= 3 else {}
        dims = _resolve_names(v.elts[0], fn) if fn is not None else v.elts[0]
        out.append((name, _dims(dims), attrs))
    return out


def _dataset_calls(tree):
    """(function name, call) of every ``xr.Dataset(...)`` call, with its enclosing function."""
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "Dataset":
                yield fn, node


def output_writers() -> list[dict]:
    found = {}
    for d in OUTPUT_DIRS:
        for path in sorted((ROOT / d).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            for fn, call in _dataset_calls(tree):
                fname = fn.name
                kw = {k.arg: k.value for k in call.keywords if k.arg}
                data = kw.get("data_vars", call.args[0] if call.args else None)
                # a name bound to a dict literal in the same function (``data = {...}``)
                if isinstance(data, ast.Name):
                    for node in ast.walk(tree):
                        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict)
                                and any(isinstance(t, ast.Name) and t.id == data.id for t in node.targets)):
                            data = node.value
                            break
                variables = _variables(data, fn)
                coords = _variables(kw.get("coords"), fn)
                if not variables:
                    continue
                key = f"{module}:{fname}"
                found.setdefault(key, {"key": key, "path": str(path.relative_to(ROOT)), "vars": [], "coords": []})
                found[key]["vars"] += variables
                found[key]["coords"] += coords
    return sorted(found.values(), key=lambda w: (w["key"] not in OUTPUT_FILES, w["key"]))


def outputs_page() -> str:
    lines = ["# Output files", "",
             "The variables of every NetCDF file tisearch writes, generated when this site is built from the",
             "code that builds each file's Dataset (its variable names, dimensions and attribute dictionaries).",
             "Every file goes through one writer, `tisearch/outputs/cf.py`, which makes it CF-1.8: strings as",
             "char arrays, times as doubles in `seconds since` the splash, a `crs` grid-mapping variable for",
             "grids on the search plane, a `history` line. Positions `x`, `y` are metres on the search plane,",
             "a Lambert azimuthal equal-area projection whose PROJ string is the attribute `crs_proj4`.", "",
             "The other files a command writes (figures, Markdown reports, the plan's GeoJSON, KML, GPX and CSV)",
             "are described in the [exports how-to](../how-to/exports.md).", ""]
    for w in output_writers():
        title = OUTPUT_FILES.get(w["key"], f"`{w['key']}`")
        note = OUTPUT_NOTES.get(w["key"])
        lines += [f"## {title}", "", f"Built by `{w['key'].replace(':', '.')}` in `{w['path']}`.", "",
                  *([note, ""] if note else []),
                  "| variable | dimensions | meaning | units |", "|---|---|---|---|"]
        for kind, items in (("", w["vars"]), ("coordinate: ", w["coords"])):
            for name, dims, attrs in items:
                meaning = attrs.get("long_name") or attrs.get("standard_name") or ""
                if attrs.get("flag_meanings"):
                    meaning += f" (flags: {attrs['flag_meanings']})"
                lines.append(f"| {kind}`{name}` | {_cell(dims)} | {_cell(meaning)} | {_cell(attrs.get('units', ''))} |")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Equations: functions whose docstring's first line starts "Eq. N:"
# ---------------------------------------------------------------------------------------------
def _decorators(fn) -> set[str]:
    return {ast.unparse(d).split("(")[0] for d in fn.decorator_list}


def equation_functions() -> list[dict]:
    out = []
    for d in EQUATION_DIRS:
        for path in sorted((ROOT / d).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            parents = {}
            for node in ast.walk(tree):
                for child in ast.iter_child_nodes(node):
                    parents[child] = node
            for fn in ast.walk(tree):
                if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                doc = ast.get_docstring(fn)
                first = doc.strip().splitlines()[0].strip() if doc else ""
                m = EQ_RE.match(first)
                if not m:
                    continue
                owner = parents.get(fn)
                qual = f"{owner.name}.{fn.name}" if isinstance(owner, ast.ClassDef) else fn.name
                deco = _decorators(fn)
                if "ti.pyfunc" in deco:
                    where = "Taichi kernels (CPU and GPU) and host Python"
                elif deco & {"ti.kernel", "ti.func", "ti.real_func"}:
                    where = "Taichi: CPU and GPU"
                else:
                    where = "host (numpy, scipy): CPU"
                out.append({"eq": int(m.group(1)), "sub": m.group(2), "function": qual,
                            "path": str(path.relative_to(ROOT)), "line": fn.lineno,
                            "summary": first, "where": where, "kind": ", ".join(sorted(deco)) or "Python"})
    return sorted(out, key=lambda r: (r["eq"], r["sub"], r["path"], r["line"]))


def equation_table() -> str:
    rows = equation_functions()
    if not rows:
        return "*No function's docstring starts with `Eq. N:` yet.*"
    lines = ["| eq. | function | file | runs | first line of its docstring |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['eq']}{r['sub']} | `{r['function']}` | `{r['path']}` | {r['where']} | "
                     f"{_cell(r['summary'])} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Benchmark records
# ---------------------------------------------------------------------------------------------
def records_tables(purpose: str) -> str:
    if not RECORDS.is_file():
        return (f"*The {purpose} tables are generated from the benchmarks' records "
                "(`benchmarks/records.py`), which this checkout does not hold yet.*")
    spec = importlib.util.spec_from_file_location("tisearch_benchmark_records", RECORDS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.markdown_tables(purpose)
    return text.strip() or f"*No {purpose} record is stored under `benchmarks/results/{purpose}/` yet.*"


def study_table(folder: str, name: str) -> str:
    """``latest_table()`` of the benchmark script ``benchmarks/FOLDER/NAME.py``, which builds a page's table
    from its records (the script is loaded by path; its imports at the top are the standard library's)."""
    path = ROOT / "benchmarks" / folder / f"{name}.py"
    if not (RECORDS.is_file() and path.is_file()):
        return f"*The table is generated from the {name} records, which this checkout lacks.*"
    spec = importlib.util.spec_from_file_location(f"tisearch_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.latest_table()


def _script_summary(path: Path) -> str:
    text = path.read_text()
    if path.suffix == ".py":
        doc = ast.get_docstring(ast.parse(text, filename=str(path)))
        return doc.strip().splitlines()[0] if doc else ""
    comments = [ln.lstrip("# ").strip() for ln in text.splitlines()[1:6] if ln.startswith("#")]
    return comments[0] if comments else ""


def benchmark_list() -> str:
    """Every benchmark script under benchmarks/ (not helpers: names starting with _), with its summary."""
    scripts = [p for p in sorted((ROOT / "benchmarks").rglob("*"))
               if p.suffix in (".py", ".sh") and not p.name.startswith("_") and p.name != "records.py"
               and "results" not in p.relative_to(ROOT / "benchmarks").parts]
    if not scripts:
        return "*No benchmark script in this checkout.*"
    lines = ["| script | measures |", "|---|---|"]
    for p in scripts:
        lines.append(f"| `{p.relative_to(ROOT)}` | {_cell(_script_summary(p))} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
PLACEHOLDERS = {
    "explanation/model.md": {"<!-- equations -->": equation_table},
    "explanation/performance.md": {"<!-- records: speed -->": lambda: records_tables("speed"),
                                   "<!-- benchmarks -->": benchmark_list},
    "explanation/validation.md": {"<!-- records: accuracy -->": lambda: records_tables("accuracy")},
    "how-to/calibrate-containment.md": {"<!-- records: containment_calibration -->":
                                        lambda: study_table("accuracy", "containment_calibration")},
    "how-to/patterns.md": {"<!-- records: pattern_table -->": lambda: study_table("studies", "pattern_table")},
}
GENERATED = {"reference/cli.md": cli_page, "reference/settings.md": settings_page,
             "reference/outputs.md": outputs_page}


def build(open_file) -> None:
    for name, make in GENERATED.items():
        with open_file(name, "w") as f:
            f.write(make())
    for name, subs in PLACEHOLDERS.items():
        with open_file(name, "r") as f:
            text = f.read()
        for marker, make in subs.items():
            if marker not in text:
                raise SystemExit(f"docs/{name}: the placeholder {marker} is missing")
            text = text.replace(marker, make())
        with open_file(name, "w") as f:
            f.write(text)


if __name__ == "__main__" and "mkdocs_gen_files" not in sys.modules:
    for make in GENERATED.values():
        print(make())
    print(equation_table())
    print(records_tables("speed"))
else:
    import mkdocs_gen_files

    build(mkdocs_gen_files.open)
