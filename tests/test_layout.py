"""The package layout holds: every module opens with a docstring, the modules import one
another without a cycle, and the ROS-free math imports neither ROS nor the nodes and
tools that wrap it."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = ('aeropend_msgs_util', 'aeropend_plant', 'aeropend_control')
#: aeropend_control's ROS-free level: the designs and the simulator
DESIGN = ('aeropend_control.hinf', 'aeropend_control.reference', 'aeropend_control.switched',
          'aeropend_control.simulation')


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


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports when it is imported (module level, not inside
    functions), with the packages each import loads on the way (but not ``name``'s own
    packages: they are loading already when it is)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in tree.body:   # module level only: a function's import runs later
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            targets = [mod] + [f'{mod}.{a.name}' for a in node.names]
        elif isinstance(node, ast.If):   # if TYPE_CHECKING: nothing runs
            continue
        else:
            continue
        for t in targets:
            parts = t.split('.')
            for i in range(1, len(parts) + 1):
                candidate = '.'.join(parts[:i])
                if candidate in MODULES and not (name + '.').startswith(candidate + '.'):
                    found.add(candidate)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def test_the_scan_sees_the_packages():
    # (a scan that found nothing would pass every test below)
    assert {'aeropend_control.switched.law', 'aeropend_control.simulation.batch',
            'aeropend_control.nodes.hinf_node', 'aeropend_control.tools.cli',
            'aeropend_plant.model', 'aeropend_msgs_util.spin'} <= set(MODULES)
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


def test_a_cycle_is_found():
    """The check above on a graph with a cycle (it must be able to fail)."""
    global GRAPH
    saved = GRAPH
    GRAPH = dict(saved, **{'aeropend_control.simulation.closed_loop': saved[
        'aeropend_control.simulation.closed_loop'] | {'aeropend_control.simulation.batch'}})
    try:
        with pytest.raises(AssertionError, match='closed_loop'):
            test_no_import_cycles()
    finally:
        GRAPH = saved


def _reach(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        for dep in GRAPH[todo.pop()]:
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


@pytest.mark.parametrize('name', [m for m in sorted(MODULES) if m.startswith(DESIGN)])
def test_the_math_is_ros_free(name):
    """Designs and the simulator import no node, no tool, and nothing that imports rclpy."""
    wrapped = [d for d in _reach(name) | {name}
               if d.startswith(('aeropend_control.nodes', 'aeropend_control.tools'))]
    assert not wrapped, f'{name} imports {wrapped}'
    for dep in _reach(name) | {name}:
        tree = ast.parse(MODULES[dep].read_text())
        roots = {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                 for a in n.names}
        roots |= {n.module.split('.')[0] for n in ast.walk(tree)
                  if isinstance(n, ast.ImportFrom) and n.module and not n.level}
        assert not roots & {'rclpy', 'rosidl_runtime_py', 'rcl_interfaces'}, \
            f'{name} reaches {dep}, which imports ROS'
