"""Data flows one way (env -> trainer -> run store -> server/export): the import graph says so."""

import json
import subprocess
import sys

import pytest


def imported_after(*modules: str) -> set[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {list(modules)!r}: importlib.import_module(name)\n"
        "print(json.dumps(sorted(sys.modules)))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, check=True)  # fmt: skip
    return set(json.loads(result.stdout.strip().splitlines()[-1]))


def _under(modules: set[str], *packages: str) -> list[str]:
    return sorted(m for m in modules if any(m == p or m.startswith(p + ".") for p in packages))


@pytest.mark.parametrize(
    "reader",
    [
        # Everything the server loads, the lazily imported rendering and explainers included.
        ("cac_explain.server.app", "cac_explain.rendering", "cac_explain.rendering.rollout",
         "cac_explain.rendering.scene", "cac_explain.explain.intervention"),
        ("cac_explain.export", "cac_explain.export.comparison_figures", "cac_explain.compare"),
        ("cac_explain.runs", "cac_explain.runs.sweep_manifest"),
    ],
)  # fmt: skip
def test_readers_never_import_the_trainer_or_the_sweep_runner(reader):
    modules = imported_after(*reader)
    assert not _under(modules, "cac_explain.training", "cac_explain.sweep", "ray")


def test_the_trainer_never_imports_the_server_or_exporters():
    modules = imported_after("cac_explain.training", "cac_explain.sweep")
    assert not _under(modules, "cac_explain.server", "cac_explain.export", "fastapi", "viser")


def _imports_in(package: str) -> dict[str, set[str]]:
    """Every module each file of ``package`` imports, at any depth (lazy imports included)."""
    import ast
    from pathlib import Path

    import cac_explain

    root = Path(cac_explain.__file__).parent
    found = {}
    for path in sorted(
        (root / package.replace("cac_explain.", "").replace(".", "/")).rglob("*.py")
    ):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        found[str(path.relative_to(root.parent))] = names
    return found


@pytest.mark.parametrize(
    "package",
    ["cac_explain.server", "cac_explain.rendering", "cac_explain.explain", "cac_explain.export",
     "cac_explain.compare", "cac_explain.runs"],
)  # fmt: skip
def test_no_reader_module_imports_the_trainer_even_lazily(package):
    offenders = {
        path: _under(names, "cac_explain.training", "cac_explain.sweep")
        for path, names in _imports_in(package).items()
    }
    assert not {path: bad for path, bad in offenders.items() if bad}


def test_the_causal_library_imports_nothing_of_the_run_store_or_above():
    """`causal/` is a library on the ground floor: the run store reads its method names, never the
    other way round."""
    allowed = tuple(f"cac_explain.{name}" for name in ("causal", "extras", "lazy", "numbers"))
    offenders = {
        path: sorted(n for n in names if n.startswith("cac_explain") and not n.startswith(allowed))
        for path, names in _imports_in("cac_explain.causal").items()
    }
    assert not {path: bad for path, bad in offenders.items() if bad}


def test_no_module_imports_a_private_name_of_another():
    """A leading underscore means "this module's own": another module that needs it needs a
    public name. Read from the source, lazy imports inside functions included."""
    import ast
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "cac_explain"
    found = []
    for path in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cac_explain"):
                found += [
                    f"{path.relative_to(package.parent)}: {node.module}.{alias.name}"
                    for alias in node.names
                    if alias.name.startswith("_") and not alias.name.startswith("__")
                ]
    assert not found, found


def test_the_cli_imports_no_torch():
    """`cac-explain tasks`, `--help` and the rest start without paying for torch: every
    sub-command's options come from torch-free modules (training.config, agents.config)."""
    code = ("import json, sys; from cac_explain.cli import build_parser; build_parser(); "
            "print(json.dumps(sorted(sys.modules)))")  # fmt: skip
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, check=True)  # fmt: skip
    modules = set(json.loads(result.stdout))
    assert "torch" not in modules, _under(modules, "cac_explain")
    # `serve --help` states the server's defaults (server.limits) without the web stack.
    assert "fastapi" not in modules and "cac_explain.server.app" not in modules


def test_the_server_and_the_cli_share_one_render_budget():
    import inspect

    from cac_explain.cli import build_parser
    from cac_explain.server import create_app
    from cac_explain.server.limits import DEFAULT_RENDER_CACHE_MB

    default = inspect.signature(create_app).parameters["render_cache_mb"].default
    serve = build_parser().parse_args(["serve"])
    assert default == serve.render_cache_mb == DEFAULT_RENDER_CACHE_MB > 0


# Where the run's contract may be read key by key: the run store itself, the trainer (and sweep
# runner) that writes runs, and the importers that write imported runs.
_CONTRACT_OWNERS = (
    "cac_explain/runs/",
    "cac_explain/training/",
    "cac_explain/sweep/",
    "cac_explain/importers/",
)
_CONTRACT_DICTS = ("config", "run_info")


def _holds_contract(node, names: set[str]) -> bool:
    """Whether an expression's value is (part of) a run's contract dict: `x.config` or
    `x.run_info` (not an object's own `self.config`), `x.contract.to_dict()`, a name that holds
    one, an item or `.get` of one, a call given one (`flat(run.config)`, `zip(runs, configs)`),
    or a comprehension of those."""
    import ast

    if isinstance(node, ast.Attribute) and node.attr in _CONTRACT_DICTS:
        return not (isinstance(node.value, ast.Name) and node.value.id == "self")
    if isinstance(node, ast.Name):
        return node.id in names
    if isinstance(node, ast.Subscript):
        return _holds_contract(node.value, names)
    if isinstance(node, ast.Call):
        func = node.func
        if isinstance(func, ast.Attribute) and func.attr == "to_dict":
            return isinstance(func.value, ast.Attribute) and func.value.attr == "contract"
        if isinstance(func, ast.Attribute) and func.attr in ("get", "items", "values"):
            return _holds_contract(func.value, names)
        return any(_holds_contract(arg, names) for arg in node.args)
    if isinstance(node, (ast.ListComp, ast.GeneratorExp, ast.SetComp)):
        return _holds_contract(node.elt, names)
    return False


def _contract_names(scope) -> set[str]:
    """Names in a function that hold (part of) a run's contract dict: assigned one, or looping
    over one (to a fixed point)."""
    import ast

    def names_in(target) -> set[str]:
        return {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}

    def own_nodes(node):
        # The scope's own statements: a function defined inside it is a scope of its own.
        for child in ast.iter_child_nodes(node):
            yield child
            if not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                yield from own_nodes(child)

    def loop_targets(target, iterable) -> set[str]:
        # `for run, config in zip(runs, configs)`: only `config` holds what `configs` holds.
        if (
            isinstance(iterable, ast.Call)
            and isinstance(iterable.func, ast.Name)
            and iterable.func.id == "zip"
            and isinstance(target, ast.Tuple)
            and len(target.elts) == len(iterable.args)
        ):
            return {
                name
                for element, source in zip(target.elts, iterable.args, strict=True)
                if _holds_contract(source, names)
                for name in names_in(element)
            }
        return names_in(target) if _holds_contract(iterable, names) else set()

    nodes = list(own_nodes(scope))
    names: set[str] = set()
    while True:
        before = len(names)
        for node in nodes:
            if isinstance(node, ast.Assign) and _holds_contract(node.value, names):
                for target in node.targets:
                    names |= names_in(target)
            elif isinstance(node, (ast.AnnAssign, ast.NamedExpr)) and node.value is not None:
                if _holds_contract(node.value, names):
                    names |= names_in(node.target)
            elif isinstance(node, (ast.For, ast.comprehension)):
                names |= loop_targets(node.target, node.iter)
        if len(names) == before:
            return names


def run_contract_reads(source: str) -> list[str]:
    """Places in `source` that read a key of a run's config or info dict (`x.config[...]`,
    `x.config.get(...)`, the same on `run_info`), a named key of a local variable that holds
    one (`config = run.config; config.get("preset")`), or name run.json instead of asking the
    run."""
    import ast

    tree = ast.parse(source)
    # Per node, the names that hold a contract in the functions around it (closures included).
    held_in: dict[int, set[str]] = {}
    functions = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)
    for scope in [tree, *(n for n in ast.walk(tree) if isinstance(n, functions))]:
        held = _contract_names(scope)
        for node in ast.walk(scope):
            held_in[id(node)] = held_in.get(id(node), set()) | held
    found = []
    for node in ast.walk(tree):
        target, key = None, None
        if isinstance(node, ast.Subscript):
            target, key = node.value, node.slice
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
        ):
            target, key = node.func.value, node.args[0] if node.args else None
        if isinstance(target, ast.Attribute) and target.attr in _CONTRACT_DICTS:
            found.append((node.lineno, f"line {node.lineno}: .{target.attr} read by key"))
        elif (
            isinstance(target, ast.Name)
            and target.id in held_in[id(node)]
            and isinstance(key, ast.Constant)
            and isinstance(key.value, str)
        ):
            read = f"{target.id}[{key.value!r}] read from the contract"
            found.append((node.lineno, f"line {node.lineno}: {read}"))
        if isinstance(node, ast.Constant) and node.value == "run.json":
            found.append((node.lineno, f"line {node.lineno}: 'run.json' named"))
    return [text for _, text in sorted(found)]


def test_the_contract_check_finds_a_planted_read():
    planted = 'def f(run):\n    return run.config.get("causal_interval"), run.run_info["seed"]\n'
    assert len(run_contract_reads(planted)) == 2
    assert run_contract_reads('open(run_dir / "run.json")') == ["line 1: 'run.json' named"]
    assert run_contract_reads("def f(run):\n    return run.train_config.causal_interval\n") == []


def test_the_contract_check_reads_through_local_variables():
    through_locals = (
        "def labels(runs):\n"
        "    configs = [flat(run.config) for run in runs]\n"
        "    for run, config in zip(runs, configs):\n"
        "        print(config.get('preset'))\n"
        "    settings = runs[0].contract.to_dict()\n"
        "    return settings['seed']\n"
    )
    assert run_contract_reads(through_locals) == [
        "line 4: config['preset'] read from the contract",
        "line 6: settings['seed'] read from the contract",
    ]
    # Every setting compared by name, none read for its meaning: the variant labels' diff.
    generic = (
        "def differ(runs):\n"
        "    configs = [run.contract.to_dict() for run in runs]\n"
        "    return {k for c in configs for k in c if c.get(k) != configs[0].get(k)}\n"
    )
    assert run_contract_reads(generic) == []


def test_only_the_run_store_the_trainer_and_the_importers_read_the_run_contract_by_key():
    from pathlib import Path

    import cac_explain

    root = Path(cac_explain.__file__).parent
    offenders = {}
    for path in sorted(root.rglob("*.py")):
        name = str(path.relative_to(root.parent))
        if name.startswith(_CONTRACT_OWNERS):
            continue
        reads = run_contract_reads(path.read_text())
        if reads:
            offenders[name] = reads
    assert not offenders


def shapes_defined_twice(explain_classes: dict[str, type], api_classes: dict[str, type]) -> list:
    """API models named like an explain result type that are neither that type nor derived from
    it (or it from them): one shape spelled twice, bound to drift apart."""
    return sorted(
        name
        for name, api in api_classes.items()
        if (result := explain_classes.get(name)) is not None
        and not (issubclass(api, result) or issubclass(result, api))
    )


def _classes_of(*modules) -> dict[str, type]:
    import inspect

    return {
        name: value
        for module in modules
        for name, value in vars(module).items()
        if inspect.isclass(value) and value.__module__.startswith("cac_explain.")
    }


def test_the_shape_check_finds_a_planted_copy():
    from pydantic import BaseModel

    from cac_explain.explain.stages import Stage

    class PlantedStage(BaseModel):  # the same fields, written again
        start_step: int

    class ServedStage(Stage):
        pass

    assert shapes_defined_twice({"Stage": Stage}, {"Stage": PlantedStage}) == ["Stage"]
    assert shapes_defined_twice({"Stage": Stage}, {"Stage": ServedStage}) == []


def test_every_api_model_named_like_an_explain_result_is_that_result():
    import importlib
    import pkgutil

    import cac_explain.explain
    from cac_explain.server import models

    explain = [
        importlib.import_module(f"cac_explain.explain.{info.name}")
        for info in pkgutil.iter_modules(cac_explain.explain.__path__)
    ]
    explain_classes = _classes_of(*explain)
    api_classes = _classes_of(models)
    # The shapes both sides have today: served as the explain layer defines them.
    assert {"Stage", "GroupStage", "StageChecks"} <= set(explain_classes) & set(api_classes)
    assert shapes_defined_twice(explain_classes, api_classes) == []


def test_the_export_formats_are_listed_once():
    """`export/formats.py` is the one table of exports: no other module names a download's media
    type, and the page's menu has no list of its own (it reads the server's listing)."""
    from pathlib import Path

    import cac_explain
    from cac_explain.export.formats import MEDIA_TYPES

    root = Path(cac_explain.__file__).parent
    # JSON and octet streams are also every API answer's and every binary's: not export-specific.
    generic = {"application/json", "application/octet-stream"}
    media_types = {m for m in MEDIA_TYPES.values() if m not in generic}
    sources = [p for p in root.rglob("*.py") if p != root / "export" / "formats.py"]
    sources += sorted((root.parent / "web").glob("*.js"))
    offenders = [
        f"{path.name}: {media_type}"
        for path in sources
        for media_type in media_types
        if f'"{media_type}"' in path.read_text()
    ]
    assert not offenders, offenders
    menu = (root.parent / "web" / "exports.js").read_text()
    assert not any(f'format: "{fmt}"' in menu for fmt in MEDIA_TYPES), "a second export list"


def test_every_router_is_in_the_one_list_and_every_api_model_in_models():
    """The app includes `server.routers.ROUTERS`, and a router module outside it would be dead;
    the API's models live in `server/models.py`, none in a router."""
    import ast
    import importlib
    import pkgutil
    from pathlib import Path

    from cac_explain.server import routers
    from cac_explain.server.routers import ROUTERS

    modules = [m.name for m in pkgutil.iter_modules(routers.__path__)]
    for name in modules:
        module = importlib.import_module(f"cac_explain.server.routers.{name}")
        assert module.router in ROUTERS, f"routers/{name}.py is not in ROUTERS"
    assert len(ROUTERS) == len(modules)
    folder = Path(routers.__file__).parent
    models = [
        f"{path.name}: {node.name}"
        for path in sorted(folder.glob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ClassDef)
        and any(getattr(base, "id", None) == "BaseModel" for base in node.bases)
    ]
    assert not models, models


def algorithm_name_lists(source: str, names: set[str]) -> list[str]:
    """Places in `source` that list or branch on algorithm names: a tuple, list or set of them,
    a dict keyed by them only, a comparison with one (`algo == "td3"`, `algo in (...)`). A
    default (`algo="cac"`) names one algorithm and lists none."""
    import ast

    def is_name(node) -> bool:
        return isinstance(node, ast.Constant) and node.value in names

    def strings(nodes) -> list:
        return [n for n in nodes if isinstance(n, ast.Constant) and isinstance(n.value, str)]

    found = []
    for node in ast.walk(ast.parse(source)):
        listed = None
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            listed = strings(node.elts)
        elif isinstance(node, ast.Dict):
            listed = strings(key for key in node.keys if key is not None)
        if listed and all(is_name(n) for n in listed):
            found.append(f"line {node.lineno}: {[n.value for n in listed]}")
        if isinstance(node, ast.Compare) and any(map(is_name, [node.left, *node.comparators])):
            found.append(f"line {node.lineno}: {ast.unparse(node)}")
    return sorted(set(found))


def test_the_algorithm_check_finds_a_planted_list():
    names = {"cac", "sac", "td3"}
    planted = (
        'STUDY_ALGOS = ("cac",)\n'
        'CONFIG_CLASSES = {"cac": SACConfig, "sac": SACConfig, "td3": TD3Config}\n'
        'def make(algo="cac"):\n'
        '    return TD3() if algo == "td3" else SAC()\n'
    )
    assert algorithm_name_lists(planted, names) == [
        "line 1: ['cac']",
        "line 2: ['cac', 'sac', 'td3']",
        "line 4: algo == 'td3'",
    ]
    # A preset's entries are keyed by preset family beside "train": not a list of algorithms.
    assert algorithm_name_lists('PRESET = {"train": {}, "sac": {}, "td3": {}}', names) == []


def test_the_algorithms_are_listed_once():
    """`agents/algorithms.py` is the one table of algorithms: no other module lists their names
    or branches on one. The importers name their sources' algorithms (SB3's "sac", "td3",
    "ppo"), which are not ours."""
    from pathlib import Path

    import cac_explain
    from cac_explain.agents import ALGORITHMS

    root = Path(cac_explain.__file__).parent
    exempt = (root / "agents" / "algorithms.py", root / "importers")
    offenders = {
        str(path.relative_to(root)): found
        for path in sorted(root.rglob("*.py"))
        if not any(path == e or e in path.parents for e in exempt)
        if (found := algorithm_name_lists(path.read_text(), set(ALGORITHMS)))
    }
    assert not offenders
