"""What the packages import is what they declare: a ROS user's `rosdep install` and `pip
install -r requirements-ros.txt` give every module the code under src/ imports.

ROS-free and offline. Each rosdep key below was resolved by hand with rosdep 0.27 against
a ros/rosdistro snapshot for jazzy on ubuntu:noble (`rosdep resolve KEY --os=ubuntu:noble
--rosdistro=jazzy`): all are apt packages. What has no apt package (python-control,
slycot, cvxpy, mcap, foxglove-sdk, Dask, threadpoolctl; rosdep has unpinned pip keys for
a few) is in requirements-ros.txt, pinned, and requirements.txt includes that file.
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS_ROS = 'requirements-ros.txt'

#: rosdep key -> the module it provides, for the keys that are not ROS packages (a ROS
#: package's key is its module's name). Resolved for jazzy/noble: all apt packages.
MODULE_OF_KEY = {
    'python3-numpy': 'numpy',
    'python3-scipy': 'scipy',
    'python3-yaml': 'yaml',
    'python3-matplotlib': 'matplotlib',
    'python3-tqdm': 'tqdm',
    'python3-pytest': 'pytest',
}
#: PyPI distribution in requirements-ros.txt -> the modules it provides
MODULES_OF_DISTRIBUTION = {
    'numpy': {'numpy'},
    'scipy': {'scipy'},
    'matplotlib': {'matplotlib'},
    'control': {'control'},
    'slycot': {'slycot'},
    'cvxpy': {'cvxpy'},
    'clarabel': {'clarabel'},
    'scs': {'scs'},
    'mcap': {'mcap'},
    'mcap-ros2-support': {'mcap_ros2'},
    'foxglove-sdk': {'foxglove'},
    'dask': {'dask'},
    'distributed': {'distributed'},
    'threadpoolctl': {'threadpoolctl'},
}
#: pinned for ROS users though nothing under src/ imports them, and why
NOT_IMPORTED = {
    'clarabel': "cvxpy's solver, chosen by name ('CLARABEL')",
    'scs': "cvxpy's fallback solver, chosen by name ('SCS')",
    'dask': 'what distributed runs (its version pinned with it)',
}
DEPEND_TAGS = (
    'depend',
    'build_depend',
    'build_export_depend',
    'buildtool_depend',
    'buildtool_export_depend',
    'exec_depend',
    'test_depend',
    'doc_depend',
)
RUNTIME_TAGS = ('depend', 'exec_depend')
# REP 144 package names; rosdep's Python keys on Python 3 are python3-<name>
ROS_NAME = re.compile(r'^[a-z][a-z0-9]*(_[a-z0-9]+)*$')
PYTHON_KEY = re.compile(r'^python3-[a-z0-9][a-z0-9._-]*[a-z0-9]$')
PIN = re.compile(r'^([A-Za-z0-9][A-Za-z0-9._-]*)(\[[a-z0-9,]+\])?==([0-9][0-9A-Za-z.+!-]*)$')


@dataclass
class Package:
    name: str
    path: Path
    keys: dict[str, list[str]] = field(default_factory=dict)  # tag -> keys


def read_package_xml(path: Path) -> tuple[Package | None, list[str]]:
    """The package a package.xml describes, and what is wrong with it (format 3, REP 149)."""
    problems = []
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        return None, [f'{path}: not well-formed XML: {exc}']
    if root.tag != 'package' or root.get('format') != '3':
        problems.append(f'{path}: root must be <package format="3">')
    name = (root.findtext('name') or '').strip()
    if name != path.parent.name:
        problems.append(f"{path}: <name> {name!r} is not its folder's name {path.parent.name!r}")
    for tag in ('version', 'description', 'maintainer', 'license'):
        if not (root.findtext(tag) or '').strip():
            problems.append(f'{path}: <{tag}> missing or empty')
    if root.findtext('export/build_type') != 'ament_python':
        problems.append(f'{path}: <export><build_type> must be ament_python')
    package = Package(name, path.parent)
    seen: dict[str, str] = {}
    for tag in DEPEND_TAGS:
        for element in root.findall(tag):
            key = (element.text or '').strip()
            package.keys.setdefault(tag, []).append(key)
            if not (ROS_NAME.match(key) or PYTHON_KEY.match(key)):
                problems.append(
                    f'{path}: <{tag}>{key}</{tag}> is not a well-formed key '
                    f'(a ROS package name, or python3-<name>)'
                )
            if key in seen:
                problems.append(f'{path}: {key} declared twice (<{seen[key]}> and <{tag}>)')
            seen[key] = tag
    return package, problems


def read_pins(path: Path) -> tuple[dict[str, str], list[str], list[str]]:
    """Pins of a requirements file: ({name: version}, included files, problems)."""
    pins, includes, problems = {}, [], []
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        if line.startswith('-r '):
            includes.append(line[3:].strip())
            continue
        match = PIN.match(line)
        if not match:
            problems.append(f'{path.name}:{number}: {line!r} is not NAME==VERSION')
            continue
        name = match.group(1).lower().replace('_', '-')
        if name in pins:
            problems.append(f'{path.name}:{number}: {name} pinned twice')
        pins[name] = match.group(3)
    return pins, includes, problems


def imported_modules(package_dir: Path) -> dict[str, list[str]]:
    """Top-level modules imported anywhere in a package's Python files (module and function
    level, ``importlib.import_module`` with a literal name), but not relative imports, the
    standard library or setup.py (run by colcon at build time) -> where."""
    found: dict[str, list[str]] = {}
    for source in sorted(package_dir.rglob('*.py')):
        if source.name == 'setup.py' and source.parent == package_dir:
            continue
        tree = ast.parse(source.read_text(), filename=str(source))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif (
                isinstance(node, ast.Call)
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
                and ast.unparse(node.func) in ('importlib.import_module', 'import_module')
            ):
                names = [node.args[0].value]
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names:
                    found.setdefault(top, []).append(
                        f'{source.relative_to(package_dir)}:{node.lineno}'
                    )
    return found


def check_tree(
    root: Path,
    module_of_key=MODULE_OF_KEY,
    modules_of_distribution=MODULES_OF_DISTRIBUTION,
    not_imported=NOT_IMPORTED,
) -> list[str]:
    """Every problem with the declarations of the packages under ``root``/src: malformed
    package.xml files and requirements, imports declared nowhere, declarations nothing
    imports. An empty list: all is declared."""
    problems = []
    packages = []
    for xml in sorted((root / 'src').glob('*/package.xml')):
        package, found = read_package_xml(xml)
        problems += found
        if package is not None:
            packages.append(package)
    pins, _includes, found = read_pins(root / REQUIREMENTS_ROS)
    problems += found
    for name in pins:
        if name.startswith('ros-'):
            problems.append(f'{REQUIREMENTS_ROS}: {name} is a ROS wheel; rosdep installs ROS')
        if name not in modules_of_distribution:
            problems.append(f'{REQUIREMENTS_ROS}: {name} has no entry in the module map')
    from_pip = {m for name in pins for m in modules_of_distribution.get(name, ())}
    everywhere_imported = set()
    for package in packages:
        declared = {}
        for tag in RUNTIME_TAGS:
            for key in package.keys.get(tag, []):
                declared[module_of_key.get(key, key)] = key
        imports = imported_modules(package.path)
        everywhere_imported |= set(imports)
        for module, where in sorted(imports.items()):
            if module == package.name or module in declared or module in from_pip:
                continue
            problems.append(
                f'{package.name}: imports {module} ({", ".join(where[:3])}) but '
                f'neither its package.xml nor {REQUIREMENTS_ROS} declares it'
            )
        for module, key in sorted(declared.items()):
            if module not in imports and not (
                key.startswith('python3-') and key not in module_of_key
            ):
                problems.append(f'{package.name}: declares {key}, which nothing in it imports')
        for key in sorted({k for keys in package.keys.values() for k in keys}):
            if key.startswith('python3-') and key not in module_of_key:
                problems.append(
                    f'{package.name}: {key} is not a key resolved for jazzy/noble '
                    f'(add it to the map once rosdep resolves it)'
                )
    for name in sorted(pins):
        modules = modules_of_distribution.get(name, set())
        if modules and not modules & everywhere_imported and name not in not_imported:
            problems.append(
                f'{REQUIREMENTS_ROS}: {name} is pinned but nothing under src/ imports it'
            )
    return problems


# ------------------------------------------------------------------ the repository itself
def test_every_import_under_src_is_declared():
    problems = check_tree(ROOT)
    assert not problems, '\n'.join(problems)


def test_requirements_txt_includes_the_ros_and_docs_files_and_pins_each_package_once():
    pins, includes, problems = read_pins(ROOT / 'requirements.txt')
    ros_pins, ros_includes, ros_problems = read_pins(ROOT / REQUIREMENTS_ROS)
    docs_pins, docs_includes, docs_problems = read_pins(ROOT / 'requirements-docs.txt')
    assert not problems + ros_problems + docs_problems
    assert includes == [REQUIREMENTS_ROS, 'requirements-docs.txt']
    assert not ros_includes and not docs_includes
    assert not set(pins) & set(ros_pins), 'a pin in both files'
    assert not set(pins) & set(docs_pins) and not set(ros_pins) & set(docs_pins)
    assert {name for name in pins if name.startswith('ros-jazzy-')}, "the venv's ROS wheels"
    # What a ROS install gets from rosdep instead is pinned for the venv here.
    assert {'pyyaml', 'tqdm'} <= set(pins)


def test_module_map_agrees_with_the_installed_distributions():
    """The map of requirements-ros.txt's distributions to modules, against the metadata
    of what `make setup` installed (so a misspelt module or distribution shows)."""
    installed = importlib.metadata.packages_distributions()
    for name, modules in MODULES_OF_DISTRIBUTION.items():
        version = importlib.metadata.version(name)
        assert version == read_pins(ROOT / REQUIREMENTS_ROS)[0][name], name
        for module in modules:
            owners = {d.lower().replace('_', '-') for d in installed.get(module, [])}
            assert name in owners, f'{module} is not from {name} (installed: {owners})'
    for key, module in MODULE_OF_KEY.items():
        assert importlib.util.find_spec(module) is not None, key


def test_ros_package_keys_are_importable_ros_packages():
    """The keys that are ROS packages name modules this ROS 2 install has (rosdep resolved
    each to ros-jazzy-<name> by hand)."""
    for xml in sorted((ROOT / 'src').glob('*/package.xml')):
        package, _ = read_package_xml(xml)
        for tag in RUNTIME_TAGS:
            for key in package.keys.get(tag, []):
                if not key.startswith('python3-'):
                    assert importlib.util.find_spec(key) is not None, f'{package.name}: {key}'


def test_license_file_is_the_apache_2_0_text_the_packages_name():
    text = (ROOT / 'LICENSE').read_text()
    assert text.lstrip().startswith(
        'Apache License\n                           Version 2.0, January 2004'
    )
    assert 'END OF TERMS AND CONDITIONS' in text
    assert '9. Accepting Warranty or Additional Liability.' in text
    for xml in sorted((ROOT / 'src').glob('*/package.xml')):
        assert ET.parse(xml).getroot().findtext('license') == 'Apache-2.0', xml


# -------------------------------------------------------------- the checker, on a tree of its own
def _tree(tmp_path: Path, package_xml: str, module: str, requirements: str = '') -> Path:
    pkg = tmp_path / 'src' / 'demo_pkg'
    (pkg / 'demo_pkg').mkdir(parents=True, exist_ok=True)
    (pkg / 'package.xml').write_text(package_xml)
    (pkg / 'setup.py').write_text('from setuptools import setup\nsetup()\n')
    (pkg / 'demo_pkg' / '__init__.py').write_text('')
    (pkg / 'demo_pkg' / 'mod.py').write_text(module)
    (tmp_path / REQUIREMENTS_ROS).write_text(requirements)
    return tmp_path


def _xml(*depends: str, fmt: str = '3', name: str = 'demo_pkg') -> str:
    lines = '\n'.join(f'  <{tag}>{key}</{tag}>' for tag, key in depends)
    return (
        f'<?xml version="1.0"?>\n<package format="{fmt}">\n  <name>{name}</name>\n'
        f'  <version>0.1.0</version>\n  <description>d</description>\n'
        f'  <maintainer email="m@example.org">m</maintainer>\n'
        f'  <license>Apache-2.0</license>\n{lines}\n'
        f'  <export><build_type>ament_python</build_type></export>\n</package>\n'
    )


GOOD_MODULE = 'import numpy as np\nfrom rclpy.node import Node\nfrom . import mod\n'


def test_checker_passes_a_tree_that_declares_its_imports(tmp_path):
    root = _tree(
        tmp_path, _xml(('exec_depend', 'rclpy'), ('exec_depend', 'python3-numpy')), GOOD_MODULE
    )
    assert check_tree(root) == []


def test_checker_fails_when_an_import_is_added_without_a_declaration(tmp_path):
    module = GOOD_MODULE + '\n\ndef design():\n    import control\n    return control\n'
    root = _tree(
        tmp_path, _xml(('exec_depend', 'rclpy'), ('exec_depend', 'python3-numpy')), module
    )
    (problem,) = check_tree(root)
    assert 'demo_pkg: imports control (demo_pkg/mod.py:7)' in problem
    (tmp_path / REQUIREMENTS_ROS).write_text('control==0.10.2\n')
    assert check_tree(root) == []
    # importlib.import_module with a literal name counts too; a test_depend does not declare.
    (tmp_path / 'src/demo_pkg/demo_pkg/late.py').write_text(
        "import importlib\nyaml = importlib.import_module('yaml')\n"
    )
    assert ['imports yaml' in p for p in check_tree(root)] == [True]
    root = _tree(
        tmp_path,
        _xml(('exec_depend', 'rclpy'), ('test_depend', 'python3-numpy')),
        GOOD_MODULE,
        'control==0.10.2\n',
    )
    assert any('imports numpy' in p for p in check_tree(root))


def test_checker_fails_on_malformed_declarations(tmp_path):
    bad = _xml(
        ('exec_depend', 'rclpy'),
        ('exec_depend', 'python3-numpy'),
        ('exec_depend', 'rclpy'),
        ('exec_depend', 'python-yaml'),
        ('exec_depend', 'Python3-Foo'),
        ('exec_depend', 'python3-cvxpy'),
        ('exec_depend', 'python3-scipy'),
        fmt='2',
    )
    root = _tree(tmp_path, bad, GOOD_MODULE, 'control>=0.10\nros-jazzy-rclpy==7.1.6\n')
    text = '\n'.join(check_tree(root))
    assert 'root must be <package format="3">' in text
    assert 'rclpy declared twice' in text
    assert 'python-yaml</exec_depend> is not a well-formed key' in text
    assert 'Python3-Foo</exec_depend> is not a well-formed key' in text
    assert 'python3-cvxpy is not a key resolved for jazzy/noble' in text
    assert 'declares python3-scipy, which nothing in it imports' in text
    assert "'control>=0.10' is not NAME==VERSION" in text
    assert 'ros-jazzy-rclpy is a ROS wheel' in text
    (tmp_path / 'src/demo_pkg/package.xml').write_text("<package format='3'><name>")
    assert 'not well-formed XML' in check_tree(root)[0]


def test_checker_fails_on_a_stale_pin(tmp_path):
    root = _tree(
        tmp_path,
        _xml(('exec_depend', 'rclpy'), ('exec_depend', 'python3-numpy')),
        GOOD_MODULE,
        'slycot==0.7.1\n',
    )
    assert check_tree(root) == [
        f'{REQUIREMENTS_ROS}: slycot is pinned but nothing under src/ imports it'
    ]


def test_checker_wants_the_folder_name_as_package_name(tmp_path):
    root = _tree(
        tmp_path,
        _xml(('exec_depend', 'rclpy'), ('exec_depend', 'python3-numpy'), name='other_pkg'),
        GOOD_MODULE,
    )
    assert any("is not its folder's name" in p for p in check_tree(root))
