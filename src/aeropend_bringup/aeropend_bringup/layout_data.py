"""The layout data the Foxglove app and Lichtblick import, from foxglove-sdk's layout model.

The format the apps import (*Layouts* → *Import from file*) and export, made from a
layout built with foxglove-sdk's layout model (ROS-free).

The SDK writes a layout as a nested ``{version, content}`` tree of splits and panels (what
its notebook and remote-layout APIs take). The apps' import takes the exported *layout
data* instead (Lichtblick 1.28.1: ``LayoutData``, checked by ``validateLayoutData`` in
``packages/suite-base/src/util/layout.ts``):

- ``configById``: every panel's config, by panel id ``<panelType>!<key>`` (the type is
  read back from the id, up to the ``!``);
- ``layout``: a react-mosaic tree of those ids, each split binary:
  ``{direction, first, second, splitPercentage}`` (the SDK's n-item splits are nested,
  their proportions kept);
- ``globalVariables``, ``userNodes`` (objects) and ``playbackConfig`` (with a numeric
  ``speed``).

A panel's title goes into its config under the key each app reads: ``foxglovePanelTitle``
(Foxglove) and ``lichtblickPanelTitle`` (Lichtblick).
"""

from __future__ import annotations

import json
import re
from typing import Any

#: the config keys the apps take a panel's title from
TITLE_KEYS = ('foxglovePanelTitle', 'lichtblickPanelTitle')
#: what a layout plays at by default: real time
PLAYBACK_CONFIG = {'speed': 1.0}


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def _key(title: str | None, taken: set[str], panel_type: str) -> str:
    slug = re.sub(r'\W+', '-', (title or panel_type).lower()).strip('-') or 'panel'
    key, n = f'{panel_type}!{slug}', 2
    while key in taken:
        key, n = f'{panel_type}!{slug}-{n}', n + 1
    return key


def _mosaic(node: dict, configs: dict[str, dict]) -> str | dict:
    """Return the mosaic tree of one SDK node (panel or split).

    Its panels' configs go into ``configs``.
    """
    if node['type'] == 'panel':
        key = _key(node.get('title'), set(configs), node['panelType'])
        config = dict(node.get('config') or {})
        if node.get('title'):
            config.update({k: node['title'] for k in TITLE_KEYS})
        configs[key] = config
        return key
    if node['type'] != 'split':
        raise ValueError(f'a {node["type"]!r} container has no mosaic form here')
    items = node['items']
    if not items:
        raise ValueError('an empty split')
    weights = [float(item.get('proportion', 1)) for item in items]
    trees = [_mosaic(item['content'], configs) for item in items]

    def nest(i: int) -> str | dict:
        if i == len(trees) - 1:
            return trees[i]
        return {
            'direction': node['direction'],
            'first': trees[i],
            'second': nest(i + 1),
            'splitPercentage': 100.0 * weights[i] / sum(weights[i:]),
        }

    return nest(0)


def layout_data(layout) -> dict[str, Any]:
    """Return the exported layout data of a ``foxglove.layouts.Layout``."""
    tree = _drop_none(json.loads(layout.to_json()))
    configs: dict[str, dict] = {}
    mosaic = _mosaic(tree['content'], configs)
    return {
        'configById': configs,
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': dict(PLAYBACK_CONFIG),
        'layout': mosaic,
    }
