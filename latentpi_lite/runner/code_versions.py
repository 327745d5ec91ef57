"""The code that computes each experiment's jobs, fingerprinted, and its version in the job keys.

A job's key holds ``Job.code_version`` (:mod:`latentpi_lite.runner.jobs`). An experiment names
its version (an int, ``CODE_VERSION``) and the modules its job functions live in; the
*fingerprint* is the sha256 of every package module those modules import (statically, at module
level or inside functions, followed transitively through ``config``, ``validate``, ``core``, ``tasks`` and
``experiments``; the runner and the pipeline do not compute results and are not followed), each
module read as its syntax tree with docstrings dropped (comments and layout never reach the tree),
so a typo fix in a comment or docstring keeps the cache and any change of code changes it.

The registry, package data ``data/code_versions.json``, says under which fingerprint each
experiment's version was last registered. :func:`code_version` returns:

* the experiment's int version when the current fingerprint is the registered one (the keys of
  the committed records are these ints);
* otherwise ``"source-v<version>-<fingerprint>"``: code edited since registration computes its
  jobs afresh under keys of its own (nothing cached with other code is served; a bump of the
  version changes them too), and returns to the cached records if the edit is undone.

After an edit, ``python -m latentpi_lite code-versions`` shows which experiments and modules
differ; ``--register`` records the current fingerprints under the current versions: bump the
experiment's ``CODE_VERSION`` first when the edit changes what it computes; register without a
bump only when the committed tables re-render byte-identical (docs/decisions.md, 'Runner').
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import logging
import re
from collections.abc import Iterable
from pathlib import Path

PACKAGE = "latentpi_lite"
PACKAGE_DIR = Path(__file__).resolve().parents[1]
REGISTRY_PATH = PACKAGE_DIR / "data" / "code_versions.json"
#: Sub-packages (and top-level modules) whose code can change what a job computes: followed.
COMPUTING = ("config", "validate", "core", "tasks", "experiments")
_SOURCE_VERSION = re.compile(r"^source-v[0-9]+-[0-9a-f]{64}$")

logger = logging.getLogger(__name__)


def is_source_version(value: object) -> bool:
    """Whether ``value`` is an unregistered code version, ``"source-v<int>-<sha256 hex>"``."""
    return isinstance(value, str) and bool(_SOURCE_VERSION.match(value))


def _module_path(module: str) -> Path | None:
    """The file of package module ``module`` (``a.b`` -> ``a/b.py`` or ``a/b/__init__.py``), None if none."""
    if module != PACKAGE and not module.startswith(PACKAGE + "."):
        return None
    parts = module.split(".")[1:]
    base = PACKAGE_DIR.joinpath(*parts)
    for path in (base.with_suffix(".py") if parts else None, base / "__init__.py"):
        if path is not None and path.is_file():
            return path
    return None


def _is_computing(module: str) -> bool:
    parts = module.split(".")
    return len(parts) >= 2 and parts[0] == PACKAGE and parts[1] in COMPUTING


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` without the docstrings of its module, classes and functions (in place)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _parse(module: str) -> ast.Module:
    path = _module_path(module)
    if path is None:
        raise ValueError(f"code_versions: {module!r} is not a module of {PACKAGE} (no file under {PACKAGE_DIR})")
    try:
        return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError, UnicodeDecodeError) as error:
        raise ValueError(f"code_versions: cannot parse {path}: {error}") from error


def module_hash(module: str) -> str:
    """sha256 (hex) of ``module``'s syntax tree without docstrings (``ast.dump``, no line numbers)."""
    tree = _strip_docstrings(_parse(module))
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode("utf-8")).hexdigest()


def _imports(module: str, tree: ast.Module) -> set[str]:
    """Package modules ``module`` imports anywhere in its source (``from pkg import x``: ``pkg`` and,
    if it is a module, ``pkg.x``)."""
    is_package = _module_path(module) is not None and _module_path(module).name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if _module_path(name) is not None}


@functools.cache
def computing_modules(roots: tuple[str, ...]) -> tuple[str, ...]:
    """The sorted package modules reachable from ``roots`` by imports through :data:`COMPUTING`
    (the roots themselves included; a package's ``__init__`` counts when imported)."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        todo.extend(name for name in _imports(module, _parse(module)) if _is_computing(name) and name not in seen)
    return tuple(sorted(seen))


@functools.cache
def module_hashes(roots: tuple[str, ...]) -> dict[str, str]:
    """``{module: module_hash}`` over :func:`computing_modules` of ``roots`` (cached per process)."""
    return {module: module_hash(module) for module in computing_modules(roots)}


def fingerprint(roots: Iterable[str]) -> str:
    """sha256 (hex) over the sorted ``(module, module_hash)`` pairs of :func:`module_hashes`."""
    pairs = sorted(module_hashes(tuple(sorted(roots))).items())
    return hashlib.sha256(json.dumps(pairs, separators=(",", ":")).encode("ascii")).hexdigest()


def read_registry(path: Path = REGISTRY_PATH) -> dict[str, dict]:
    """The registry ``{experiment: {"code_version", "roots", "fingerprint", "modules"}}``; a missing
    file is an empty registry, a malformed one a ``ValueError`` naming the path and the entry."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: cannot read the code-version registry: {error}") from error
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the code-version registry must be a JSON object, got {type(data).__name__}")
    for experiment, entry in data.items():
        if not (isinstance(entry, dict) and isinstance(entry.get("code_version"), int)
                and isinstance(entry.get("fingerprint"), str) and isinstance(entry.get("roots"), list)
                and isinstance(entry.get("modules"), dict)):
            raise ValueError(f"{path}: entry {experiment!r} needs code_version (int), roots (list), "
                             f"fingerprint (str) and modules (object), got {entry!r}")
    return data


def _registry_now(path: Path) -> dict[str, dict]:
    """:func:`read_registry`, read again only when the file changes (listing a sweep asks per job)."""
    try:
        stat = path.stat()
        version = (stat.st_mtime_ns, stat.st_size, stat.st_ino)
    except FileNotFoundError:
        version = None
    return _read_registry_version(path, version)


@functools.lru_cache(maxsize=8)
def _read_registry_version(path: Path, version: tuple | None) -> dict[str, dict]:
    return read_registry(path)


_WARNED: set[tuple[str, str]] = set()


def code_version(experiment: str, version: int, roots: Iterable[str],
                 registry_path: Path = REGISTRY_PATH) -> int | str:
    """What ``Job.code_version`` holds for ``experiment``'s jobs: ``version`` if the code under
    ``roots`` has the fingerprint registered for (``experiment``, ``version``), else
    ``"source-v<version>-<fingerprint>"`` (logged once per process at WARNING with the modules that differ)."""
    roots = tuple(sorted(roots))
    current = fingerprint(roots)
    entry = _registry_now(Path(registry_path)).get(experiment)
    if entry is not None and entry["code_version"] == version and entry["fingerprint"] == current:
        return version
    if (experiment, current) not in _WARNED:
        _WARNED.add((experiment, current))
        logger.warning("the code of experiment %r differs from its registered code version %s (%s): its jobs are "
                       "keyed by the source and computed afresh; `python -m latentpi_lite code-versions` says more",
                       experiment, version, describe_change(experiment, version, roots, entry))
    return f"source-v{int(version)}-{current}"


def describe_change(experiment: str, version: int, roots: tuple[str, ...], entry: dict | None) -> str:
    """In words, why ``experiment``'s code is not the registered one (changed modules named)."""
    if entry is None:
        return "not registered"
    if entry["code_version"] != version:
        return f"registered as version {entry['code_version']}, the code says {version}"
    now = module_hashes(tuple(sorted(roots)))
    changed = sorted(name for name in now.keys() & entry["modules"].keys() if now[name] != entry["modules"][name])
    added, removed = sorted(now.keys() - entry["modules"].keys()), sorted(entry["modules"].keys() - now.keys())
    parts = [f"changed {', '.join(changed)}" if changed else "", f"new {', '.join(added)}" if added else "",
             f"gone {', '.join(removed)}" if removed else ""]
    return "; ".join(part for part in parts if part) or "fingerprint differs"


def registry_entry(version: int, roots: Iterable[str]) -> dict:
    """The registry entry of the current code under ``roots`` at ``version``."""
    roots = tuple(sorted(roots))
    return {"code_version": int(version), "roots": list(roots), "fingerprint": fingerprint(roots),
            "modules": module_hashes(roots)}


def status(experiments: dict[str, tuple[int, tuple[str, ...]]], registry_path: Path = REGISTRY_PATH) -> list[str]:
    """One line per experiment (``{name: (version, roots)}``): registered, or what differs."""
    registry = read_registry(registry_path)
    lines = []
    for name, (version, roots) in sorted(experiments.items()):
        roots = tuple(sorted(roots))
        entry = registry.get(name)
        if entry is not None and entry["code_version"] == version and entry["fingerprint"] == fingerprint(roots):
            lines.append(f"{name}: code version {version}, registered ({len(entry['modules'])} modules)")
        else:
            lines.append(f"{name}: code version {version}, NOT registered: "
                         f"{describe_change(name, version, roots, entry)}")
    return lines


def register(experiments: dict[str, tuple[int, tuple[str, ...]]], registry_path: Path = REGISTRY_PATH) -> Path:
    """Write the current code of every experiment into the registry (atomically), keeping other entries."""
    from latentpi_lite import provenance

    registry = read_registry(registry_path)
    registry.update({name: registry_entry(version, roots) for name, (version, roots) in experiments.items()})
    text = json.dumps(dict(sorted(registry.items())), indent=1, sort_keys=True) + "\n"
    return provenance.atomic_write_text(Path(registry_path), text)
