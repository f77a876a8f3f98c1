"""A bag's ``metadata.yaml`` (rosbag2_bagfile_information, version 9): read and write it.

Also the two values the metadata carries as strings: a channel's offered QoS profiles
(YAML) and the ``messages_lost`` custom data (JSON ``{topic: count}``) the recorder
writes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import yaml

from ..oserrors import os_error_reason
from .errors import BagError, yaml_problem

#: rosbag2 metadata version written by Jazzy.
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
#: custom_data key of metadata.yaml: a JSON object ``{topic: messages the recorder lost}``.
MESSAGES_LOST_KEY = 'messages_lost'

_SAFE_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def parse_qos_yaml(topic: str, qos_profiles_yaml: str) -> list:
    """Parse a channel's ``offered_qos_profiles`` YAML string into a list of mappings.

    Raises
    ------
    ValueError
        Not YAML, or not a list of mappings (the message names ``topic``).
    """
    if not qos_profiles_yaml or not qos_profiles_yaml.strip():
        return []
    try:
        value = yaml.safe_load(qos_profiles_yaml)
    except yaml.YAMLError as exc:
        raise ValueError(
            f'offered QoS profiles of {topic} are not valid YAML: {yaml_problem(exc)}'
        ) from None
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise ValueError(
            f'offered QoS profiles of {topic} must be a YAML list of mappings, got {value!r}'
        )
    return value


def load_metadata(path: Path) -> dict:
    """Read the ``rosbag2_bagfile_information`` mapping of the metadata.yaml at ``path``.

    Raises
    ------
    BagError
        Unreadable, not UTF-8, not YAML or not rosbag2 metadata (one line naming it).
    """
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagError(f'{path}: cannot read bag metadata: {os_error_reason(exc)}') from None
    except UnicodeDecodeError as exc:
        raise BagError(f'{path}: bag metadata is not UTF-8 text (byte {exc.start})') from None
    except yaml.YAMLError as exc:
        raise BagError(f'{path}: bag metadata is not valid YAML ({yaml_problem(exc)})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('rosbag2_bagfile_information'), dict):
        raise BagError(f'{path}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)')
    return doc['rosbag2_bagfile_information']


def parse_lost(where: str, value: Any) -> dict[str, int]:
    """Parse the ``messages_lost`` custom data (a JSON object string) into ``{topic: count}``.

    Raises
    ------
    BagError
        Not JSON, or not a mapping of topics to counts >= 0 (naming ``where``).
    """
    if value is None:
        return {}
    try:
        lost = json.loads(value) if isinstance(value, str) else value
    except json.JSONDecodeError as exc:
        raise BagError(
            f'{where}: custom_data {MESSAGES_LOST_KEY} is not JSON ({exc.msg})'
        ) from None
    if not isinstance(lost, dict) or not all(
        isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) and v >= 0
        for k, v in lost.items()
    ):
        raise BagError(
            f'{where}: custom_data {MESSAGES_LOST_KEY} must map topics to counts '
            f'>= 0, got {value!r}'
        )
    return dict(lost)


def write_metadata_yaml(folder: Path, info: dict, interim: bool = False) -> None:
    """Write ``folder/metadata.yaml``, replaced atomically: a reader never sees half of it.

    Parameters
    ----------
    folder : Path
        The bag folder.
    info : dict
        The ``rosbag2_bagfile_information`` mapping.
    interim : bool
        The rewrites while recording: JSON, which is YAML too (flow style) and is written
        in C, fast enough for a recorder beside a 1 kHz loop (docs/notes/bag-storage.md).
        The final one, at close, is block-style YAML as rosbag2 writes it.

    Raises
    ------
    BagError
        metadata.yaml cannot be written (one line naming it and the reason).
    """
    document = {'rosbag2_bagfile_information': info}
    if interim:
        text = json.dumps(document, indent=1) + '\n'
    else:
        text = yaml.dump(document, Dumper=_SAFE_DUMPER, sort_keys=False, default_flow_style=False)
    tmp = folder / 'metadata.yaml.tmp'
    try:
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, folder / 'metadata.yaml')
    except OSError as exc:
        raise BagError(
            f'{folder / "metadata.yaml"}: cannot write: {os_error_reason(exc)}'
        ) from None
