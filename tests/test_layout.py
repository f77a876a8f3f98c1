"""The package layout holds: every module opens with a docstring, the modules import one
another without a cycle, the ROS-free math imports neither ROS nor the nodes and tools
that wrap it, each package keeps its levels apart (a ROS-free top level, bag storage
included; the rclpy runtime helpers in ``runtime/``; the nodes in ``nodes/``), and
aeropend_bringup (the orchestration) sits above the other three: it may import them all,
none of them imports it."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = ('aeropend_msgs_util', 'aeropend_plant', 'aeropend_control', 'aeropend_bringup')
#: the packages under aeropend_bringup: what it runs
BELOW_BRINGUP = ('aeropend_msgs_util', 'aeropend_plant', 'aeropend_control')
#: the ROS-free level: the designs, the simulator, the studies on them, the controller
#: node's cores (sampling, bumpless transfer, anti-windup) and the plant node's (pacing)
DESIGN = (
    'aeropend_control.hinf',
    'aeropend_control.reference',
    'aeropend_control.switched',
    'aeropend_control.simulation',
    'aeropend_control.metrics',
    'aeropend_control.studies',
    'aeropend_control.sampling',
    'aeropend_control.bumpless',
    'aeropend_control.windup',
    'aeropend_plant.pacing',
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for path in sorted((root / pkg).rglob('*.py')):
            parts = path.relative_to(root).with_suffix('').parts
            if parts[-1] == '__init__':
                parts = parts[:-1]
            out['.'.join(parts)] = path
    return out


MODULES = _modules()


def _type_checking(node) -> bool:
    test = getattr(node, 'test', None)
    return isinstance(node, ast.If) and (
        getattr(test, 'id', None) == 'TYPE_CHECKING'
        or getattr(test, 'attr', None) == 'TYPE_CHECKING'
    )


def _import_statements(body, module_level: bool):
    """The import statements that run with ``body``: at module level those of the module
    and of its ``if``/``try``/``with`` blocks (not of functions, which run later), or, with
    ``module_level`` False, every one anywhere; never those under ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif _type_checking(node):
            yield from _import_statements(node.orelse, module_level)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if not module_level:
                yield from _import_statements(node.body, module_level)
        else:
            for field in ('body', 'orelse', 'finalbody', 'handlers'):
                yield from _import_statements(getattr(node, field, []), module_level)


def _imports(name: str, path: Path, module_level: bool = True) -> set[str]:
    """The project modules ``name`` imports (when it is imported, or with ``module_level``
    False anywhere in it), with the packages each import loads on the way. Its own
    packages are loading already when it is, so an edge to one counts only where a name
    is taken from it (``from . import NODES``)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in _import_statements(tree.body, module_level):
        from_package = None
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:
                base = package.split('.')
                base = base[: len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            targets = [mod] + [f'{mod}.{a.name}' for a in node.names]
            if any(f'{mod}.{a.name}' not in MODULES for a in node.names):
                from_package = mod
        for t in targets:
            parts = t.split('.')
            for i in range(1, len(parts) + 1):
                candidate = '.'.join(parts[:i])
                own = (name + '.').startswith(candidate + '.')
                if (
                    candidate in MODULES
                    and (not own or candidate == from_package)
                    and candidate != name
                ):
                    found.add(candidate)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}
#: every import anywhere in a module, functions included: what running it may load
USES = {name: _imports(name, path, module_level=False) for name, path in MODULES.items()}


def test_the_scan_sees_the_packages():
    # (a scan that found nothing would pass every test below)
    assert {
        'aeropend_control.switched.law',
        'aeropend_control.simulation.batch',
        'aeropend_control.nodes.hinf_node',
        'aeropend_bringup.cli',
        'aeropend_bringup.scenario.supervisor',
        'aeropend_bringup.bagtools.analysis',
        'aeropend_control.studies.sweep',
        'aeropend_plant.model',
        'aeropend_msgs_util.runtime.spin',
        'aeropend_msgs_util.bag.reader',
        'aeropend_msgs_util.nodes.recorder_node',
        'aeropend_plant.nodes.plant_node',
    } <= set(MODULES)
    assert 'aeropend_control.switched.polytope' in GRAPH['aeropend_control.switched.lmi']
    assert 'aeropend_control.hinf' in GRAPH['aeropend_control.nodes.hinf_node']


@pytest.mark.parametrize('name', sorted(MODULES))
def test_every_module_opens_with_a_docstring(name):
    doc = ast.get_docstring(ast.parse(MODULES[name].read_text()))
    assert doc and len(doc.split()) >= 5, f'{name} has no docstring naming what it holds'


def test_no_import_cycles():
    state: dict[str, int] = {}

    def visit(name, path):
        state[name] = 1
        for dep in sorted(GRAPH[name]):
            if state.get(dep) == 1:
                raise AssertionError(' -> '.join(path + [name, dep]))
            if dep not in state:
                visit(dep, path + [name])
        state[name] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [])


@pytest.mark.parametrize(
    'importer, imported',
    [
        ('aeropend_control.simulation.closed_loop', 'aeropend_control.simulation.batch'),
        # a package importing a module that takes a name from it (graph_node: NODES)
        ('aeropend_control.nodes', 'aeropend_control.nodes.graph_node'),
    ],
)
def test_a_cycle_is_found(importer, imported):
    """The check above on the real graph with one import more that closes a cycle (it
    must be able to fail)."""
    global GRAPH
    saved = GRAPH
    GRAPH = dict(saved, **{importer: saved[importer] | {imported}})
    try:
        with pytest.raises(AssertionError, match=imported.rsplit('.', 1)[-1]):
            test_no_import_cycles()
    finally:
        GRAPH = saved


def _reach(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        for dep in USES[todo.pop()]:
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


#: imported with every ROS module refused: what the design level may load
_ROS_FREE_IMPORT = """
import importlib, importlib.abc, sys
class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if top.startswith(('rclpy', 'rcl', 'rmw', 'rosidl', 'rosgraph', 'ament_index')) \\
                or top.endswith(('_msgs', '_interfaces')):
            raise ImportError(f'{name} is ROS')
sys.meta_path.insert(0, NoRos())
for m in sys.argv[1:]:
    importlib.import_module(m)
"""

DESIGN_MODULES = [m for m in sorted(MODULES) if m.startswith(DESIGN)]


@pytest.mark.parametrize('name', DESIGN_MODULES)
def test_the_math_reaches_no_node_or_tool(name):
    """Designs, the simulator and the nodes' cores use no node and no tool, even inside a
    function."""
    wrapped = [
        d
        for d in _reach(name) | {name}
        if d.startswith(('aeropend_control.nodes', 'aeropend_bringup', 'aeropend_plant.nodes'))
    ]
    assert not wrapped, f'{name} uses {wrapped}'


def test_the_math_imports_no_ros():
    """Everything the design level may load, functions' imports included, imports with
    rclpy and every message package refused."""
    import subprocess
    import sys

    reached = sorted(set(DESIGN_MODULES).union(*(_reach(m) for m in DESIGN_MODULES)))
    assert 'aeropend_plant.model' in reached  # (simulate's import inside the function)
    assert {'aeropend_control.sampling', 'aeropend_plant.pacing'} <= set(reached)
    out = subprocess.run(
        [sys.executable, '-c', _ROS_FREE_IMPORT, *reached],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    # the same check refuses a module that does import ROS
    out = subprocess.run(
        [sys.executable, '-c', _ROS_FREE_IMPORT, 'aeropend_msgs_util.runtime.messages'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0 and 'is ROS' in out.stderr


def _uses_of_bringup(uses: dict[str, set[str]]) -> list[str]:
    return sorted(
        f'{name} -> {dep}'
        for name, deps in uses.items()
        if name.startswith(BELOW_BRINGUP)
        for dep in deps
        if dep.split('.')[0] == 'aeropend_bringup'
    )


def test_nothing_below_bringup_imports_it():
    """aeropend_msgs_util, aeropend_plant and aeropend_control never import
    aeropend_bringup, not even inside a function: it runs them, they do not know it."""
    assert any(n.startswith('aeropend_bringup.') for n in MODULES)
    assert _uses_of_bringup(USES) == []
    # the same check sees such an import
    assert _uses_of_bringup(
        dict(USES, **{'aeropend_control.metrics': {'aeropend_bringup.cli'}})
    ) == ['aeropend_control.metrics -> aeropend_bringup.cli']


def test_bringup_uses_the_three_packages():
    """The orchestration is where the three packages meet (its package.xml says so)."""
    used = {
        d.split('.')[0]
        for n, deps in USES.items()
        if n.startswith('aeropend_bringup')
        for d in deps
    }
    assert set(BELOW_BRINGUP) <= used


def test_the_scenario_package_imports_nothing_inside_functions():
    """The scenario runner's modules import at the top (issue 22: the old scenario.py had
    26 imports inside functions), so that what a module needs is read in one place."""
    assert any(n.startswith('aeropend_bringup.scenario.') for n in MODULES)
    for name, path in MODULES.items():
        if name.startswith('aeropend_bringup.scenario'):
            tree = ast.parse(path.read_text())
            inner = [
                n.lineno
                for f in ast.walk(tree)
                if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                for n in ast.walk(f)
                if isinstance(n, (ast.Import, ast.ImportFrom))
            ]
            assert not inner, f'{name}: imports inside functions at lines {inner}'


# -- the three levels of aeropend_msgs_util and aeropend_plant ----------------------------

#: the rclpy helpers every node shares (issue 22: one role per module, as rclpy's own)
RUNTIME = {
    'inputs',
    'isolation',
    'matching',
    'messages',
    'params',
    'qos',
    'spin',
    'status',
    'topic_selection',
}
#: the ROS-free levels: the packages' top levels and bag storage
ROS_FREE = [
    m
    for m in sorted(MODULES)
    if m.startswith(('aeropend_msgs_util', 'aeropend_plant'))
    and not m.startswith(('aeropend_msgs_util.runtime', 'aeropend_msgs_util.nodes'))
    and not m.startswith('aeropend_plant.nodes')
]
_ROS_LEVELS = ('aeropend_msgs_util.runtime', 'aeropend_msgs_util.nodes', 'aeropend_plant.nodes')


def test_the_levels_hold_what_they_should():
    """Storage is the bag/ package beside cdr, the runtime the rclpy helpers, ``nodes/``
    the nodes; the ROS-free top levels hold what the math and offline tools import."""
    msgs = {m.removeprefix('aeropend_msgs_util.') for m in MODULES if '.' in m}
    assert {m for m in msgs if m.startswith('runtime.')} == {f'runtime.{m}' for m in RUNTIME}
    assert {m for m in msgs if m.startswith('bag.')} == {
        f'bag.{m}'
        for m in (
            'definitions',
            'metadata',
            'writer',
            'scan',
            'reader',
            'reindex',
            'integrity',
            'errors',
        )
    }
    top = {m for m in msgs if '.' not in m and m not in ('bag', 'runtime', 'nodes')}
    # (entry and executables: the console scripts' light entry points, issue 25 item 9)
    assert top == {
        'checks',
        'oserrors',
        'streams',
        'plausible',
        'loopstats',
        'cdr',
        'entry',
        'executables',
    }
    assert 'aeropend_msgs_util.bag' in ROS_FREE and 'aeropend_plant.model' in ROS_FREE


def _node_classes(path: Path) -> list[str]:
    """The classes of a module that derive from rclpy's Node (by name, or from a node
    class of the same module, as HinfNode from ControllerNode)."""
    tree = ast.parse(path.read_text())
    text = path.read_text()
    if 'rclpy.node import Node' not in text and 'ControllerNode' not in text:
        return []
    return [
        n.name
        for n in tree.body
        if isinstance(n, ast.ClassDef)
        and any(ast.unparse(b) in ('Node', 'rclpy.node.Node', 'ControllerNode') for b in n.bases)
    ]


def test_every_node_lives_in_nodes():
    found = {m: _node_classes(p) for m, p in MODULES.items()}
    assert found['aeropend_msgs_util.nodes.recorder_node'] == ['Recorder']
    assert found['aeropend_plant.nodes.plant_node'] == ['PlantNode']
    misplaced = {m: c for m, c in found.items() if c and '.nodes.' not in m}
    assert not misplaced, f'node classes outside a nodes/ package: {misplaced}'


def _entry_modules(package: str) -> dict[str, str]:
    """The node module each name of ``package``'s ``executables.py`` runs the main() of
    (``name = main_of('module')``: the heavy imports come after the signal handlers)."""
    tree = ast.parse((SRC / package / package / 'executables.py').read_text())
    return {
        n.targets[0].id: n.value.args[0].value
        for n in tree.body
        if isinstance(n, ast.Assign)
        and isinstance(n.value, ast.Call)
        and ast.unparse(n.value.func) == 'main_of'
    }


@pytest.mark.parametrize('package', ['aeropend_msgs_util', 'aeropend_plant', 'aeropend_control'])
def test_the_executables_are_the_nodes(package):
    """Every console script of the package runs, through ``executables.py``, the main() of
    a module in its nodes/."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    scripts = [
        c.value
        for c in ast.walk(tree)
        if isinstance(c, ast.Constant) and isinstance(c.value, str) and ' = ' in c.value
    ]
    entries = _entry_modules(package)
    assert len(scripts) == len(entries) >= 3
    for script in scripts:
        target, _, name = script.split(' = ')[1].partition(':')
        assert target == f'{package}.executables', script
        module = entries[name]
        assert module.startswith(f'{package}.nodes.') and module in MODULES, script
        tree = ast.parse(MODULES[module].read_text())
        assert any(isinstance(f, ast.FunctionDef) and f.name == 'main' for f in tree.body), module


@pytest.mark.parametrize('name', ROS_FREE)
def test_the_ros_free_levels_reach_no_runtime_or_node(name):
    """The top levels and bag storage use no runtime helper, node or tool, even inside a
    function (what would make them import ROS when a function runs)."""
    wrapped = [
        d
        for d in _reach(name) | {name}
        if d.startswith(_ROS_LEVELS) or d.split('.')[0] in ('aeropend_control', 'aeropend_bringup')
    ]
    assert not wrapped, f'{name} uses {wrapped}'


def _import_refusing_ros(modules: list[str]):
    """Import ``modules`` in a fresh interpreter with every ROS module refused."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, '-c', _ROS_FREE_IMPORT, *modules],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_ros_free_levels_import_no_ros():
    """Every module of the ROS-free top levels and of bag/, with what it may load, imports
    with rclpy and every message package refused; the runtime does need ROS."""
    reached = sorted(set(ROS_FREE).union(*(_reach(m) for m in ROS_FREE)))
    assert 'aeropend_msgs_util.bag.writer' in reached
    out = _import_refusing_ros(reached)
    assert out.returncode == 0, out.stderr[-2000:]
    out = _import_refusing_ros(['aeropend_msgs_util.runtime.spin'])
    assert out.returncode != 0 and 'is ROS' in out.stderr
