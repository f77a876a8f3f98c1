"""Sphinx configuration of the aeropend docs (``make docs``: built with -W, offline).

The pages are Markdown (myst-parser). The reference is generated: the CLI from
``aeropend_bringup.cli:build_parser`` (sphinx-argparse), the nodes from the nodes
themselves (``_ext/aeropend_nodes.py``: their Specs, parameters, topics and QoS), the
ROS-free API by autodoc with numpydoc. Nothing from ROS is imported here; the autodoc'd
modules and the node extension import what they need.
"""

import re
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE / '_ext'))

project = 'aeropend'
copyright = 'aeropend developers'  # noqa: A001 (Sphinx's name)
extensions = [
    'myst_parser',
    'sphinx.ext.autodoc',
    'numpydoc',
    'sphinxarg.ext',
    'sphinxcontrib.mermaid',
    'aeropend_nodes',
]
source_suffix = {'.md': 'markdown', '.rst': 'restructuredtext'}
exclude_patterns = ['_build', 'notes']
myst_enable_extensions = ['dollarmath', 'colon_fence', 'deflist']
myst_heading_anchors = 4
myst_fence_as_directive = ['mermaid']
html_theme = 'furo'
html_title = 'aeropend'
html_static_path = ['_static']

# Offline: mermaid.js is served from _static (make docs fetches the pinned npm package
# once, with its integrity checked), not from a CDN.
mermaid_use_local = 'mermaid/mermaid.esm.min.mjs'
mermaid_include_elk = False
mermaid_version = ''

# numpydoc: no autosummary tables of every member (the pages list them), and the
# 'Attributes' of dataclasses as documented, not as a second member list.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
autodoc_default_options = {'members': True, 'undoc-members': False}
autodoc_member_order = 'bysource'
nitpicky = False


# The docstrings write absolute values and norms as |x| (|G S(j0)|, |y - r_final|), which
# reStructuredText reads as substitutions: escape each | outside ``literals``, except in
# lines that are tables.
_LITERAL = re.compile(r'(``.*?``|`[^`]*`)')


def _escape_bars(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        text = line.strip()
        if '|' not in text or text.startswith('+') or text[0] == text[-1] == '|':
            continue
        parts = _LITERAL.split(line)
        lines[i] = ''.join(
            p if k % 2 else p.replace('\\|', '|').replace('|', '\\|') for k, p in enumerate(parts)
        )


def setup(app):
    """Register the docstring fix with Sphinx."""
    app.connect('autodoc-process-docstring', _escape_bars)
