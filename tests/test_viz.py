"""The rig drawn: the ROS-free drawing, the viz node's markers in the π-step bag (decoded
with Foxglove's own MCAP and ROS 2 libraries), the GIF animation and the Foxglove layouts."""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from aeropend_bringup.layout import layout_json
from aeropend_bringup.scenario import load_scenario, run
from aeropend_msgs_util.bag import BagReader
from aeropend_plant.drawing import (
    ARROW_PER_VOLT,
    STEEL_DENSITY,
    RigDrawing,
    angle_of,
    axis_endpoints,
    rotate,
    rotation_y,
)
from aeropend_plant.rig import load_rig

REPO = Path(__file__).resolve().parents[1]
BREGANON, YAMANAKA = load_rig('breganon2021'), load_rig('yamanaka2024')


def _part(parts, name):
    (p,) = [p for p in parts if p.name == name]
    return p


def _wrapped(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


# -- the drawing ---------------------------------------------------------------------------


@pytest.mark.parametrize('theta', np.linspace(-4 * math.pi, 4 * math.pi, 37))
def test_the_rod_is_drawn_at_the_angle(theta):
    rod = _part(RigDrawing(BREGANON).parts(theta), 'rod')
    assert abs(_wrapped(angle_of(rod.orientation) - theta)) < 1e-12
    # its far end is 2 l1 along d(θ) = (−sin θ, 0, −cos θ) from the pivot
    near, far = sorted(axis_endpoints(rod), key=lambda p: math.hypot(*p))
    length = max(2 * BREGANON.params['l1'], BREGANON.params['l2'])
    assert np.allclose(near, (0, 0, 0), atol=1e-12)
    assert np.allclose(far, (-length * math.sin(theta), 0, -length * math.cos(theta)), atol=1e-12)


def test_a_positive_torque_pushes_towards_positive_theta():
    """The left propeller's arrow points along dd/dθ: a positive torque of eq. 2.1."""
    theta, h = 0.7, 1e-6
    parts = RigDrawing(BREGANON).parts(theta, thrusts=(0.3, 0.2))
    left, right = (_part(parts, f'{s}_propeller_thrust') for s in ('left', 'right'))
    tangent = np.array((-math.cos(theta), 0.0, math.sin(theta)))
    for arrow, sign, length in ((left, 1, 0.3), (right, -1, 0.2)):
        step = np.subtract(arrow.points[1], arrow.points[0])
        assert np.allclose(step, sign * length * tangent, atol=1e-12)
    # ... which is where the rod goes when θ grows
    tip = lambda a: np.array(rotate(rotation_y(a), (0, 0, -1.0)))  # noqa: E731
    assert np.allclose((tip(theta + h) - tip(theta - h)) / (2 * h), tangent, atol=1e-8)
    # no thrust, or a negative one (a propeller does not pull), draws no arrow
    quiet = RigDrawing(BREGANON).parts(theta, thrusts=(0.0, -0.1))
    assert all(_part(quiet, f'{s}_propeller_thrust').color[3] == 0 for s in ('left', 'right'))


def test_each_rig_has_its_own_parts_sized_from_its_file():
    two = RigDrawing(BREGANON).parts(0.3, 1.0)
    assert [p.name for p in two] == [
        'stand',
        'pivot',
        'rod',
        'left_propeller',
        'left_propeller_thrust',
        'right_propeller',
        'right_propeller_thrust',
        'reference',
        'label',
    ]
    one = RigDrawing(YAMANAKA).parts(0.3, 1.0)
    assert [p.name for p in one] == [
        'stand',
        'pivot',
        'rod',
        'propeller',
        'propeller_thrust',
        'counterweight',
        'reference',
        'label',
    ]
    p = YAMANAKA.params
    weight = _part(one, 'counterweight')
    # a steel sphere of m2, at L2 on the other side of the pivot from the propeller
    assert weight.scale[0] == pytest.approx(
        2 * (3 * p['m2'] / (4 * math.pi * STEEL_DENSITY)) ** (1 / 3), rel=1e-12
    )
    assert np.allclose(weight.position, (p['L2'] * math.sin(0.3), 0, p['L2'] * math.cos(0.3)))
    prop = _part(one, 'propeller')
    assert np.allclose(prop.position, (-p['L1'] * math.sin(0.3), 0, -p['L1'] * math.cos(0.3)))
    rod = _part(one, 'rod')
    assert rod.scale[2] == pytest.approx(p['L1'] + p['L2'])
    ghost = _part(one, 'reference')
    assert abs(angle_of(ghost.orientation) - 1.0) < 1e-12 and 0 < ghost.color[3] < 1
    # the list is the same length and order whatever is known
    assert [q.name for q in RigDrawing(YAMANAKA).parts(2.0)] == [q.name for q in one]


# -- the viz node in a scenario -------------------------------------------------------------


@pytest.fixture(scope='module')
def pi_step_bag(tmp_path_factory):
    """The π step of Breganon 2021 Fig. 9 (10 s, in-process lockstep), on its own domain."""
    import os

    from aeropend_msgs_util.runtime.isolation import claim_domain, release_domain

    domain = claim_domain(os.getpid() + 500)
    old = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    try:
        yield run(
            load_scenario('breganon-pi-step'),
            tmp_path_factory.mktemp('pi'),
            in_process=True,
            log=lambda *_: None,
        )
    finally:
        release_domain(domain)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec


def _decoded(bag, topic):
    (mcap,) = BagReader(bag).files
    return [m.ros_msg for m in read_ros2_messages(str(mcap), topics=[topic])]


def test_the_pi_step_bag_shows_the_rod_at_the_encoder_angle(pi_step_bag):
    """Decoded by Foxglove's libraries (mcap, mcap-ros2-support) from the bag's own schema:
    one array per 20 ms of sim time, each stamped with an encoder sample, its rod at that
    sample's angle to 1e-9 rad, the ghost at the reference, the arrows at the voltages."""
    ns = '/breganon_pi_step'
    encoder = {_ns(m.header.stamp): m.position[0] for m in _decoded(pi_step_bag, f'{ns}/encoder')}
    reference = {
        _ns(m.header.stamp): m.position[0] for m in _decoded(pi_step_bag, f'{ns}/reference')
    }
    volts = {
        _ns(m.header.stamp): list(m.effort) for m in _decoded(pi_step_bag, f'{ns}/motor_voltages')
    }
    arrays = _decoded(pi_step_bag, f'{ns}/markers')
    names = [p.name for p in RigDrawing(BREGANON).parts(0.0)]
    stamps = [_ns(a.markers[0].header.stamp) for a in arrays]
    assert stamps == [k * 20_000_000 for k in range(501)]
    worst = 0.0
    for array, stamp in zip(arrays, stamps, strict=True):
        assert len(array.markers) == len(names)
        assert all(
            _ns(m.header.stamp) == stamp and m.header.frame_id == 'world' for m in array.markers
        )
        rod = array.markers[names.index('rod')]
        q = rod.pose.orientation
        worst = max(worst, abs(_wrapped(angle_of((q.x, q.y, q.z, q.w)) - encoder[stamp])))
        # the ghost: the newest reference by then (this sample's, or the one before)
        g = array.markers[names.index('reference')].pose.orientation
        ghost = angle_of((g.x, g.y, g.z, g.w))
        assert any(
            abs(_wrapped(ghost - reference[s])) < 1e-12
            for s in (stamp, stamp - 1_000_000)
            if s in reference
        )
        # the left arrow: the newest left voltage by then, at 0.02 m/V
        arrow = array.markers[names.index('left_propeller_thrust')]
        length = math.dist(
            (arrow.points[0].x, arrow.points[0].z), (arrow.points[1].x, arrow.points[1].z)
        )
        assert (
            any(
                abs(length - max(volts[s][0], 0) * ARROW_PER_VOLT) < 1e-12
                for s in (stamp - 1_000_000, stamp - 2_000_000)
                if s in volts
            )
            or stamp == 0
        )
    assert worst < 1e-9
    # and the rod really swings up: the last array has it at π (the π step's end)
    last = arrays[-1].markers[names.index('rod')].pose.orientation
    assert abs(_wrapped(angle_of((last.x, last.y, last.z, last.w)) - math.pi)) < 0.01


def test_a_scenario_without_viz_has_no_markers(tmp_path, ros_domain):
    sc = dataclasses.replace(load_scenario('yamanaka-profile-nominal'), duration=0.2, viz=False)
    bag = run(sc, tmp_path, in_process=True, log=lambda *_: None)
    assert f'{sc.namespace}/markers' not in BagReader(bag).topics()


def test_the_viz_node_draws_at_its_rate_and_starts_over_on_a_new_timeline(context):
    from rclpy.parameter import Parameter

    from aeropend_plant.nodes.viz_node import VizNode

    node = VizNode(
        context=context,
        parameter_overrides=[
            Parameter('rig.name', value='yamanaka2024'),
            Parameter('rate_hz', value=100.0),
        ],
    )
    try:
        for k in range(50):  # 50 ms at 1 kHz: one array per 10 ms
            node._on_encoder(k * 1_000_000, 0.5)
        assert node.drawn == 5
        # a restarted plant: stamps from 0 again; once the timeline is confirmed (the
        # input's on_new_timeline) drawing goes on from there
        node._on_encoder(0, 0.5)
        assert node.drawn == 5
        node._start_over(0)
        node._on_encoder(0, 0.25)
        assert node.drawn == 6
        array = node.draw(0, 0.25)
        rod = array.markers[2].pose.orientation
        assert abs(angle_of((rod.x, rod.y, rod.z, rod.w)) - 0.25) < 1e-12
        # a rig without voltages: the arrow is the applied torque, at 1 m per N m
        from aeropend_msgs_util.cdr import encode_joint_state

        node._on_arrow(encode_joint_state(0, 0, name=['pivot'], effort=[0.15]), {})
        arrow = node.draw(1_000_000, 0.25).markers[4]
        assert math.dist(
            (arrow.points[0].x, arrow.points[0].z), (arrow.points[1].x, arrow.points[1].z)
        ) == pytest.approx(0.15)
        # a torque that cannot be read draws no arrow, and is counted
        node._on_arrow(b'\x00\x01garbage', {})
        assert node.draw(2_000_000, 0.25).markers[4].color.a == 0.0
        assert node.arrows_missed == 1
    finally:
        node.destroy_node()


def test_the_viz_node_draws_a_rod_that_turned_past_two_revolutions(context):
    """Issue 25 item 3, in the viz node: a rod that spun reads many turns (its encoder
    counts them); it is drawn where it is, never refused as beyond 4π."""
    from rclpy.parameter import Parameter

    from aeropend_msgs_util.cdr import encode_joint_state
    from aeropend_plant.nodes.viz_node import VizNode

    node = VizNode(context=context, parameter_overrides=[Parameter('rate_hz', value=1000.0)])
    try:
        turns = 8 * 2 * math.pi  # 50.27 rad: the spun rod
        for k, theta in enumerate((0.25, turns + 0.25, -turns - 0.5, 1e8 + 1.0)):
            # one sample per millisecond through the subscription's own path (read, checks)
            node.encoder_in._on_message(
                encode_joint_state(0, k * 1_000_000, name=['pivot'], position=[theta]), {}
            )
            assert node.drawn == k + 1, theta
            rod = node.array.markers[2].pose.orientation
            assert abs(_wrapped(angle_of((rod.x, rod.y, rod.z, rod.w)) - theta)) < 1e-6
            assert f'θ = {theta:.3f} rad' in node.array.markers[-1].text
        # what no encoder counts stays refused, and is counted
        node.encoder_in._on_message(
            encode_joint_state(0, 9_000_000, name=['pivot'], position=[1e10]), {}
        )
        assert node.drawn == 4
        assert node.encoder_in.counters()['/encoder implausible'] == 1
    finally:
        node.destroy_node()


# -- the animation and the layouts -----------------------------------------------------------


def test_animate_writes_the_rig_moving_as_a_gif(pi_step_bag, tmp_path):
    from PIL import Image

    gif = tmp_path / 'pi.gif'
    p = subprocess.run(
        [
            sys.executable,
            '-m',
            'aeropend_bringup.cli',
            'animate',
            str(pi_step_bag),
            '--out',
            str(gif),
            '--fps',
            '4',
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    with Image.open(gif) as im:
        assert im.n_frames == 41  # 10 s of sim time at 4 frames per second, both ends
        im.seek(0)
        first = np.asarray(im.convert('RGB')).copy()
        im.seek(40)
        last = np.asarray(im.convert('RGB')).copy()
    # the rod hangs in the first frame and stands in the last: the top half changed
    top = slice(0, first.shape[0] // 2)
    assert np.abs(first[top].astype(int) - last[top].astype(int)).sum() > 1000


@pytest.mark.parametrize(
    'args, says',
    [
        (['/no/such/bag', '--out', 'x.gif'], '/no/such/bag'),
        (['BAG', '--out', 'x.png'], 'give a file name ending in .gif'),
    ],
)
def test_animate_bad_input_is_one_line(pi_step_bag, tmp_path, args, says):
    args = [
        str(pi_step_bag) if a == 'BAG' else str(tmp_path / a) if a.startswith('x.') else a
        for a in args
    ]
    p = subprocess.run(
        [sys.executable, '-m', 'aeropend_bringup.cli', 'animate', *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and says in p.stderr and len(p.stderr.splitlines()) == 1, p.stderr


@pytest.mark.parametrize('scenario', ['breganon-pi-step', 'yamanaka-profile-nominal'])
def test_the_layouts_in_the_repository_are_the_generated_ones(scenario):
    """foxglove/*.json come from `aeropend layout`: they name the graph's real topics."""
    text = (REPO / 'foxglove' / f'{scenario}.json').read_text()
    assert text == layout_json(load_scenario(scenario))
    sc = load_scenario(scenario)
    for topic in ('markers', 'encoder', 'reference', 'torque_command', 'applied_torque'):
        assert f'"{sc.namespace}/{topic}' in text
    assert ('switching_index' in text) == ('switched' in sc.controllers)
    assert ('motor_voltages' in text) == sc.rig_has_voltages()
