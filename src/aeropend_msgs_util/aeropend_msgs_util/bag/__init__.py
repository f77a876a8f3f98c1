"""rosbag2-compatible MCAP bags without rosbag2: one public API for writing and reading.

The layout follows what ``ros2 bag record -s mcap`` (rosbag2, Jazzy) produces:

* a bag *folder* holding ``<bagname>_0.mcap`` and ``metadata.yaml``;
* the MCAP file uses profile ``ros2``; every topic is a channel with message
  encoding ``cdr`` and channel metadata ``offered_qos_profiles`` (a YAML string)
  and ``topic_type_hash``; every message type is a schema named like
  ``sensor_msgs/msg/JointState`` with encoding ``ros2msg`` whose data is the
  ``.msg`` text followed by every dependency once, each introduced by a line of
  80 ``=`` and a line ``MSG: pkg/Type``;
* chunked, uncompressed (rosbag2's default for the MCAP plugin), with message
  indexes, chunk indexes, statistics and the summary section, plus a ``rosbag2``
  metadata record holding the serialized bag metadata;
* ``metadata.yaml`` with the ``rosbag2_bagfile_information`` mapping, version 9,
  written when the bag is created and rewritten by every :meth:`BagWriter.flush`, with
  ``messages_lost`` (JSON ``{topic: count}``) in its ``custom_data``.

A bag whose writer was killed has no summary: :class:`BagReader` reads it from its
complete chunks and says so (:attr:`BagReader.warning`); :func:`reindex` repairs it, and
the repaired bag says it was (``integrity``: a repair, a run that ended early).

One concern per module, re-exported here as rosbag2_py re-exports its ``_reader``,
``_writer``, ``_reindexer`` and ``_message_definitions``: ``definitions``, ``metadata``,
``writer``, ``scan`` (the low-level MCAP scan), ``reader``, ``reindex``, ``integrity`` and
``errors``.
ROS-free (``mcap``, ``mcap_ros2``, ``numpy``, ``yaml`` and the ``.msg`` files on the share
path), so it serves offline analysis, tests and CI.
"""

from .definitions import DEFINITION_SEPARATOR, message_definition
from .errors import BagError, MessageDefinitionNotFound
from .integrity import PLANNED_DURATION_KEY, REPAIRED_KEY
from .metadata import BAG_VERSION, MESSAGES_LOST_KEY
from .reader import BagMessage, BagReader, TopicPayloads
from .reindex import ReindexReport, reindex
from .writer import BagWriter

__all__ = [
    'BAG_VERSION',
    'DEFINITION_SEPARATOR',
    'MESSAGES_LOST_KEY',
    'PLANNED_DURATION_KEY',
    'REPAIRED_KEY',
    'BagError',
    'BagMessage',
    'BagReader',
    'BagWriter',
    'MessageDefinitionNotFound',
    'ReindexReport',
    'TopicPayloads',
    'message_definition',
    'reindex',
]
