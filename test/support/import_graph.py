# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The architecture's rules, checked over the source with ``ast`` alone.

Nothing here imports the package: the modules are read as text, so a circle or
a forbidden import is found even where it would fail at import time. Every
import counts, at module level, inside a function (lazy) or under
``if TYPE_CHECKING:``. ``from pkg import name`` is an import of the submodule
``pkg.name`` when there is one, else of ``pkg``. Importing ``a.b.c`` is not
counted as importing ``a`` and ``a.b`` (their ``__init__`` run too, but a
package's ``__init__`` holding re-exports would otherwise close a circle
with every module it re-exports).

``LAYERS`` is the one statement of which folder may import which;
``docs/architecture.md`` holds :func:`layer_table` verbatim
(``python test/support/import_graph.py`` prints it).

Each ``check_*`` function returns a list of :class:`Violation`, empty when
the rule holds.
"""

import ast
from dataclasses import dataclass, field
import fnmatch
from pathlib import Path
import sys

PACKAGE = 'navprop_ros'

# lowest first: (folders of one rank, whether they are independent, what they hold). A module
# may import its own folder and any folder of a lower rank; folders of one rank marked
# independent never import each other, the others may (the circle rule still holds).
LAYERS = (
    (('core.errors',), True, "the core's exceptions"),
    (('core.frames', 'core.statistics'), False,
     'earth, rotations, geodesy; probability, containment and NEES'),
    (('core.sensors',), True, 'parameters, units, sources, the triad, Allan fits, IMU noise'),
    (('core.models',), True, 'the error models and how they are propagated'),
    (('core.engine', 'core.truth'), True,
     'the budget engine; the nonlinear strapdown and Monte Carlo truth'),
    (('errors',), True, 'the errors the programs turn into exit statuses'),
    (('messages',), True, 'CDR, ROS messages to SI values, diagnostics'),
    (('bags', 'pipeline'), True, 'reading bags; parameters to engine and router, the IMU run'),
    (('sim', 'replay'), False, 'simulated runs and bags; a bag through the engine, its outputs'),
    (('evaluation',), True, 'consistency, outages, Allan, tuning, Table 2'),
    (('node',), True, 'the ROS 2 node'),
    (('cli',), True, 'one file per program: its parser and main'),
)
# folder keys that are single modules, not folders
MODULE_KEYS = ('core.errors', 'errors')
# anyone may import these (the package's version, the core's grouping ``__init__``, the
# bundled data and its subpackages); they import only each other
FREE = ('', 'core')
FREE_TREES = ('data',)
# third-party top-level packages a folder must not import
FORBIDDEN_IN = {'core': ('rclpy', 'rosbags', 'matplotlib', 'yaml')}
# only these modules (fnmatch patterns, relative to the package) may import rclpy
RCLPY_ALLOWED = ('node', 'node.*', 'replay.live*', 'cli', 'cli.*')
# the one module allowed to use rclpy's private API
RCLPY_PRIVATE_MODULE = f'{PACKAGE}.node.rclpy_private'
RCLPY_PRIVATE_ATTRS = ('take_message', '_parameter_overrides')
# rclpy's internal modules without an underscore (the C extension is reachable through them)
RCLPY_INTERNAL_MODULES = ('rclpy.impl',)


@dataclass(frozen=True)
class Violation:
    """One broken rule: where (file and line) and what."""

    path: str
    line: int
    message: str

    def __str__(self):
        return f'{self.path}:{self.line}: {self.message}'


@dataclass(frozen=True)
class Edge:
    """An import of the project module ``target`` (or a third-party ``external``)."""

    source: str
    target: str
    line: int
    names: tuple = ()
    external: str = ''


@dataclass
class Module:
    """One parsed source file."""

    name: str
    path: Path
    tree: ast.Module
    is_package: bool
    rel: str = ''
    edges: list = field(default_factory=list)


class Project:
    """The parsed modules of the package under ``root`` and of the tests.

    Parameters
    ----------
    root : pathlib.Path
        The repository root, holding ``PACKAGE/`` and optionally ``test/``.
    package : str
        The package's name.

    """

    def __init__(self, root, package=PACKAGE):
        self.root = Path(root)
        self.package = package
        self.modules = {}
        self.tests = {}
        for path in sorted((self.root / package).rglob('*.py')):
            self._add(self.modules, path, path.relative_to(self.root))
        test_dir = self.root / 'test'
        for path in sorted(test_dir.rglob('*.py')) if test_dir.is_dir() else ():
            # test/support is on pytest's pythonpath: its modules import by their stem
            rel = path.relative_to(test_dir / 'support' if 'support' in path.parts
                                   else test_dir)
            self._add(self.tests, path, rel)
        self.local = set(self.modules) | {n for n in self.tests if '.' not in n}
        for module in (*self.modules.values(), *self.tests.values()):
            module.edges = list(self._edges(module))

    def _add(self, table, path, rel):
        parts = list(rel.with_suffix('').parts)
        is_package = parts[-1] == '__init__'
        if is_package:
            parts = parts[:-1]
        name = '.'.join(parts)
        tree = ast.parse(path.read_text(), filename=str(path))
        module = Module(name, path, tree, is_package)
        module.rel = name[len(self.package) + 1:] if name.startswith(self.package) else name
        table[name] = module

    def display(self, module):
        """Return the module's path relative to the root, for messages."""
        return str(module.path.relative_to(self.root))

    def resolve(self, dotted):
        """Return the longest prefix of ``dotted`` that is a project module, or ''."""
        parts = dotted.split('.')
        for n in range(len(parts), 0, -1):
            name = '.'.join(parts[:n])
            if name in self.modules or name in self.local:
                return name
        return ''

    def _base(self, module, node):
        if not node.level:
            return node.module or ''
        parts = module.name.split('.')
        if not module.is_package:
            parts = parts[:-1]
        parts = parts[:len(parts) - node.level + 1]
        return '.'.join(parts + ([node.module] if node.module else []))

    def _edges(self, module):
        for node in ast.walk(module.tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    target = self.resolve(alias.name)
                    yield Edge(module.name, target, node.lineno, (),
                               '' if target else alias.name.split('.')[0])
            elif isinstance(node, ast.ImportFrom):
                yield from self._from_edges(module, node)

    def _from_edges(self, module, node):
        base = self._base(module, node)
        target = self.resolve(base)
        if not target:
            yield Edge(module.name, '', node.lineno, tuple(a.name for a in node.names),
                       base.split('.')[0])
            return
        plain = []
        for alias in node.names:
            sub = f'{base}.{alias.name}'
            if sub in self.modules or sub in self.local:
                yield Edge(module.name, sub, node.lineno)
            else:
                plain.append(alias.name)
        if plain:
            yield Edge(module.name, target, node.lineno, tuple(plain))


# ---------------------------------------------------------------- import circles

def _strongly_connected(graph):
    """Tarjan's components of ``graph`` (node -> set of nodes), iteratively."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        comp.append(top)
                        if top == node:
                            break
                    out.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def _cycle_through(start, graph, members):
    """Return a shortest circle start -> ... -> start inside ``members`` (breadth first)."""
    previous = {start: None}
    queue = [start]
    for node in queue:
        for child in sorted(graph[node]):
            if child == start:
                path = [node]
                while previous[path[-1]] is not None:
                    path.append(previous[path[-1]])
                return path[::-1] + [start]
            if child in members and child not in previous:
                previous[child] = node
                queue.append(child)
    return [start, start]


def check_no_import_circle(project):
    """Report each circle of imports among the package's modules, one per component."""
    graph = {name: set() for name in project.modules}
    lines = {}
    for module in project.modules.values():
        for edge in module.edges:
            if edge.target in project.modules and edge.target != module.name:
                graph[module.name].add(edge.target)
                lines.setdefault((module.name, edge.target), edge.line)
    found = []
    for comp in _strongly_connected(graph):
        if len(comp) < 2:
            continue
        cycle = _cycle_through(comp[0], graph, set(comp))
        steps = ' -> '.join(
            f'{a} ({project.display(project.modules[a])}:{lines[a, b]})'
            for a, b in zip(cycle, cycle[1:]))
        first = project.modules[cycle[0]]
        found.append(Violation(project.display(first), lines[cycle[0], cycle[1]],
                               f'import circle: {steps} -> {cycle[-1]}'))
    return found


# ---------------------------------------------------------------- layers

def _matches(rel, key):
    return rel == key or rel.startswith(key + '.')


def folder_of(rel):
    """Return (rank, folder) of a module name relative to the package, or (None, '')."""
    if rel in FREE or any(_matches(rel, tree) for tree in FREE_TREES):
        return -1, 'free'
    for rank, (folders, _, _) in enumerate(LAYERS):
        for key in folders:
            if _matches(rel, key):
                return rank, key
    return None, ''


def _layer_problem(src_rel, dst_rel):
    src_rank, src_key = folder_of(src_rel)
    dst_rank, dst_key = folder_of(dst_rel)
    if src_rank is None or dst_rank is None:
        return None  # reported once per module by check_layers
    if src_key == 'free':
        return None if dst_key == 'free' else f'a free module imports {dst_rel}'
    if dst_key in ('free', src_key) or dst_rank < src_rank:
        return None
    if dst_rank == src_rank and not LAYERS[src_rank][1]:
        return None
    if dst_rank == src_rank:
        return f'{src_key} imports {dst_key} (same rank: neither may import the other)'
    return f'{src_key} imports {dst_key}, a higher layer (upward import)'


def check_layers(project):
    """Report each import of a folder at the module's own rank or above it."""
    found = []
    for module in project.modules.values():
        if folder_of(module.rel)[0] is None:
            found.append(Violation(project.display(module), 1,
                                   f'{module.name} is in no folder of the layer table'))
        seen = set()
        for edge in module.edges:
            if edge.target not in project.modules or edge.target == module.name:
                continue
            problem = _layer_problem(module.rel, project.modules[edge.target].rel)
            if problem and (edge.target, edge.line) not in seen:
                seen.add((edge.target, edge.line))
                found.append(Violation(project.display(module), edge.line,
                                       f'{module.name}: {problem} ({edge.target})'))
    return found


def check_third_party(project):
    """Report rclpy outside node/, replay/live*, cli/, and what core must not import."""
    found = []
    for module in project.modules.values():
        forbidden = set()
        for folder, names in FORBIDDEN_IN.items():
            if _matches(module.rel, folder):
                forbidden.update(names)
        rclpy_ok = any(fnmatch.fnmatchcase(module.rel, p) for p in RCLPY_ALLOWED)
        for edge in module.edges:
            if edge.external in forbidden:
                found.append(Violation(project.display(module), edge.line,
                                       f'{module.name} imports {edge.external}'))
            elif edge.external == 'rclpy' and not rclpy_ok:
                found.append(Violation(
                    project.display(module), edge.line,
                    f'{module.name} imports rclpy (only node/, replay/live*, cli/ may)'))
    return found


def _shown(key):
    path = key.replace('.', '/')
    return f'`{path}.py`' if key in MODULE_KEYS else f'`{path}/`'


def layer_table():
    """Return the markdown table of ``LAYERS``, as docs/architecture.md holds it."""
    rows = ['| rank | folder | holds | may import |', '|---|---|---|---|']
    for rank, (folders, independent, holds) in enumerate(LAYERS):
        lower = ('nothing of the package' if rank == 0 else
                 'rank 0' if rank == 1 else f'ranks 0-{rank - 1}')
        if len(folders) > 1:
            lower += ('; not each other' if independent else '; each other')
        rows.append(f'| {rank} | {", ".join(_shown(f) for f in folders)} | {holds} | {lower} |')
    return '\n'.join(rows) + '\n'


# ---------------------------------------------------------------- private names

def _private(name):
    return name.startswith('_') and not (name.startswith('__') and name.endswith('__'))


def _module_names(project, module):
    """Return local name -> project module it is bound to, over the whole file."""
    bound = {}
    for node in ast.walk(module.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not project.resolve(alias.name):
                    continue
                if alias.asname:
                    bound[alias.asname] = project.resolve(alias.name)
                else:
                    top = alias.name.split('.')[0]
                    bound[top] = top
        elif isinstance(node, ast.ImportFrom):
            base = project._base(module, node)
            for alias in node.names:
                sub = f'{base}.{alias.name}'
                if sub in project.modules or sub in project.local:
                    bound[alias.asname or alias.name] = sub
    return bound


def _dotted(node):
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return '.'.join([node.id, *parts[::-1]])
    return ''


_ATTR_CALLS = ('getattr', 'setattr', 'delattr', 'hasattr')


def _string_uses(project, module, bound):
    """Yield ``getattr(mod, '_x')``, ``monkeypatch.setattr(mod, '_x', ..)`` and ``'pkg.mod._x'``."""
    for node in ast.walk(module.tree):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        name = _dotted(node.func).rsplit('.', 1)[-1]
        if name not in _ATTR_CALLS:
            continue
        first = node.args[0]
        if isinstance(first, ast.Constant) and isinstance(first.value, str):
            owner, _, attr = first.value.rpartition('.')
            target = project.resolve(owner) if owner else ''
            if target == owner and target and _private(attr) and target != module.name:
                yield node.lineno, f'{name}({first.value!r}) (private name of {target})'
            continue
        head, _, rest = _dotted(first).partition('.')
        if head not in bound or len(node.args) < 2:
            continue
        second = node.args[1]
        target = '.'.join(filter(None, [bound[head], rest]))
        if isinstance(second, ast.Constant) and isinstance(second.value, str) and \
                _private(second.value) and target != module.name and \
                (target in project.modules or target in project.local):
            yield node.lineno, (f'{name}({_dotted(first)}, {second.value!r}) '
                                f'(private name of {target})')


def _private_uses(project, module):
    bound = _module_names(project, module)
    yield from _string_uses(project, module, bound)
    for edge in module.edges:
        if edge.target and edge.target != module.name:
            for name in edge.names:
                if _private(name):
                    yield edge.line, f'from {edge.target} import {name}'
    for node in ast.walk(module.tree):
        if not (isinstance(node, ast.Attribute) and _private(node.attr)):
            continue
        dotted = _dotted(node.value)
        head, _, rest = dotted.partition('.')
        if head not in bound:
            continue
        target = '.'.join(filter(None, [bound[head], rest]))
        if (target in project.modules or target in project.local) and target != module.name:
            yield node.lineno, f'{dotted}.{node.attr} (private name of {target})'


def check_no_private_imports(project):
    """Report each private name taken from another project module, package and tests."""
    found = []
    for module in (*project.modules.values(), *project.tests.values()):
        for line, what in _private_uses(project, module):
            found.append(Violation(project.display(module), line,
                                   f'{module.name} uses a private name: {what}'))
    return found


# ---------------------------------------------------------------- rclpy's private API

def _rclpy_internal(dotted):
    parts = dotted.split('.')
    return parts[0] == 'rclpy' and (any(_private(p) for p in parts) or any(
        _matches(dotted, internal) for internal in RCLPY_INTERNAL_MODULES))


def _rclpy_private_uses(module):
    for node in ast.walk(module.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _rclpy_internal(alias.name):
                    yield node.lineno, f'import {alias.name}'
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names = [a.name for a in node.names]
            if any(_rclpy_internal(f'{node.module}.{name}') for name in names):
                yield node.lineno, f'from {node.module} import {", ".join(names)}'
        elif isinstance(node, ast.Attribute) and node.attr in RCLPY_PRIVATE_ATTRS:
            yield node.lineno, f'.{node.attr}'
        elif isinstance(node, ast.Attribute) and _private(node.attr) and \
                _dotted(node.value).split('.')[0] == 'rclpy':
            yield node.lineno, f'{_dotted(node.value)}.{node.attr}'


def check_rclpy_private_api(project):
    """Report rclpy's private API anywhere but ``RCLPY_PRIVATE_MODULE``."""
    found = []
    for module in project.modules.values():
        if module.name == RCLPY_PRIVATE_MODULE:
            continue
        for line, what in _rclpy_private_uses(module):
            found.append(Violation(
                project.display(module), line,
                f'{module.name} uses rclpy\'s private API ({what}); '
                f'only {RCLPY_PRIVATE_MODULE} may'))
    return found


# ---------------------------------------------------------------- subclass checks

def _is_type_self_attr(node):
    """Tell whether ``node`` is ``type(self).attr`` or ``self.__class__.attr``."""
    if not isinstance(node, ast.Attribute):
        return False
    owner = node.value
    if isinstance(owner, ast.Call):
        return (isinstance(owner.func, ast.Name) and owner.func.id == 'type'
                and len(owner.args) == 1 and isinstance(owner.args[0], ast.Name)
                and owner.args[0].id == 'self')
    return _dotted(owner) == 'self.__class__'


def check_no_type_self_is(project):
    """Report each ``type(self).attr is ...`` (a check for a subclass) in the package."""
    found = []
    for module in project.modules.values():
        for node in ast.walk(module.tree):
            if not isinstance(node, ast.Compare) or not any(
                    isinstance(op, (ast.Is, ast.IsNot)) for op in node.ops):
                continue
            for side in (node.left, *node.comparators):
                if _is_type_self_attr(side):
                    found.append(Violation(
                        project.display(module), node.lineno,
                        f'{module.name}: type(self).{side.attr} is ... checks for a '
                        f'subclass; inject what differs instead'))
    return found


CHECKS = (check_no_import_circle, check_layers, check_third_party, check_no_private_imports,
          check_rclpy_private_api, check_no_type_self_is)


def main(argv):
    """Print the layer table, or with a root argument every violation found there."""
    if not argv:
        sys.stdout.write(layer_table())
        return 0
    project = Project(Path(argv[0]))
    found = [v for check in CHECKS for v in check(project)]
    for violation in found:
        print(violation)
    return 1 if found else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
