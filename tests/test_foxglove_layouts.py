"""The Foxglove layouts in foxglove/ are what the apps' *Import from file* takes: a check of
what Lichtblick 1.28.1's ``validateLayoutData`` requires (written from reading
packages/suite-base/src/util/layout.ts, not copied), of the mosaic tree the app renders
from ``layout``, and of the 3-D camera's place (on the pivot axis)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aeropend_bringup.layout import layout_json
from aeropend_bringup.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
LAYOUTS = sorted((REPO / 'foxglove').glob('*.json'))
#: drawing.py's frame: the pivot axis is +y
PIVOT_AXIS = np.array([0.0, 1.0, 0.0])


def _plain_object(value) -> bool:
    # (JavaScript's typeof 'object', not null, not an array)
    return isinstance(value, dict)


def import_errors(data) -> list[str]:
    """What Lichtblick 1.28.1's layout import refuses in ``data`` (empty: it is taken):
    an object with object ``configById`` and ``globalVariables``, a ``playbackConfig``
    object with a numeric ``speed``, ``userNodes`` an object where present, ``layout`` a
    panel id or a tree where present, ``version`` a number where present."""
    if not _plain_object(data):
        return ['expected an object']
    errors = []
    missing = [f for f in ('configById', 'globalVariables') if not _plain_object(data.get(f))]
    playback = data.get('playbackConfig')
    speed = playback.get('speed') if _plain_object(playback) else None
    if not isinstance(speed, (int, float)) or isinstance(speed, bool):
        missing.append('playbackConfig')
    if missing:
        errors.append('missing or invalid: ' + ', '.join(missing))
    if 'userNodes' in data and not _plain_object(data['userNodes']):
        errors.append('invalid userNodes')
    if data.get('layout') is not None and not isinstance(data['layout'], (str, dict)):
        errors.append('invalid layout')
    if data.get('version') is not None and not isinstance(data['version'], (int, float)):
        errors.append('invalid version')
    return errors


def mosaic_leaves(node) -> list[str]:
    """The panel ids of a react-mosaic tree (a leaf is an id; a parent is
    ``{direction, first, second, splitPercentage?}``), checking each parent's form."""
    if isinstance(node, str):
        return [node]
    assert set(node) <= {'direction', 'first', 'second', 'splitPercentage'}, node
    assert node['direction'] in ('row', 'column'), node
    assert 0 < node.get('splitPercentage', 50) < 100, node
    return mosaic_leaves(node['first']) + mosaic_leaves(node['second'])


def camera_position(state) -> np.ndarray:
    """Where the 3-D panel puts its camera for a ``cameraState``, relative to the target:
    three.js spherical coordinates (radius, polar phi from +y, azimuth theta =
    -thetaOffset), rotated +90 degrees about x so that three.js's y-up is the scene's
    z-up (CameraStateSettings.ts)."""
    r = state['distance']
    phi = math.radians(state['phi'])
    theta = -math.radians(state['thetaOffset'])
    x, y, z = (
        r * math.sin(phi) * math.sin(theta),
        r * math.cos(phi),
        r * math.sin(phi) * math.cos(theta),
    )
    return np.array([x, -z, y])  # R_x(+90°): (x, y, z) -> (x, -z, y)


def test_the_check_refuses_what_lichtblick_refuses():
    """The SDK's notebook tree, the files before this format, fails as the app failed on
    them ("missing or invalid fields: configById, globalVariables, playbackConfig")."""
    old = {'version': 1, 'content': {'type': 'panel', 'panelType': 'Plot', 'config': {}}}
    assert import_errors(old) == [
        'missing or invalid: configById, globalVariables, playbackConfig'
    ]
    good = {
        'configById': {},
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1},
    }
    assert import_errors(good) == []
    assert import_errors({**good, 'playbackConfig': {'speed': '1'}}) != []
    assert import_errors({**good, 'userNodes': []}) == ['invalid userNodes']
    assert import_errors({**good, 'layout': 3}) == ['invalid layout']
    assert import_errors([]) == ['expected an object']


def test_the_camera_formula_matches_the_panels_default():
    """The default camera (phi 60, thetaOffset 45) is above the x-y plane, between -y and
    +x, as the panel shows a scene by default (looking north-east and down)."""
    p = camera_position({'distance': 1.0, 'phi': 60.0, 'thetaOffset': 45.0})
    assert p[2] == pytest.approx(0.5)  # cos 60°
    assert p[0] < 0 and p[1] < 0 and p[0] == pytest.approx(p[1])


def test_there_are_layouts():
    assert {p.stem for p in LAYOUTS} >= {'breganon-pi-step', 'yamanaka-profile-nominal'}


@pytest.mark.parametrize('path', LAYOUTS, ids=lambda p: p.name)
def test_a_layout_file_imports(path):
    data = json.loads(path.read_text())
    assert import_errors(data) == [], path.name
    # every panel the tree shows has its config, and every config is shown
    leaves = mosaic_leaves(data['layout'])
    assert len(leaves) == len(set(leaves)) and set(leaves) == set(data['configById'])
    types = {pid.split('!')[0] for pid in leaves}
    assert {'ThreeDee', 'Plot', 'Parameters', 'Publish'} <= types
    # the 3-D panel looks along the pivot axis, at the pivot
    (scene,) = [c for pid, c in data['configById'].items() if pid.startswith('ThreeDee!')]
    state = scene['cameraState']
    p = camera_position(state)
    assert np.linalg.norm(np.cross(p, PIVOT_AXIS)) < 1e-9 * state['distance']
    assert np.linalg.norm(p) == pytest.approx(state['distance'])
    assert state['targetOffset'] == [0.0, 0.0, 0.0] and scene['fixedFrame'] == 'world'
    # the Publish panel sends a JointState of the pivot on the graph's reference
    (publish,) = [c for pid, c in data['configById'].items() if pid.startswith('Publish!')]
    assert publish['topicName'].endswith('/reference')
    assert publish['datatype'] == 'sensor_msgs/msg/JointState'
    value = json.loads(publish['value'])
    assert value['name'] == ['pivot'] and len(value['position']) == 1


@pytest.mark.parametrize('path', LAYOUTS, ids=lambda p: p.name)
def test_a_layout_file_is_the_generated_one(path):
    assert path.read_text() == layout_json(load_scenario(path.stem))
