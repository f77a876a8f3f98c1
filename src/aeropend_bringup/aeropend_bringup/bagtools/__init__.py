"""Bag post-processing, apart from the orchestration that records the bags.

- :mod:`.analysis`: a bag's series, metrics and figure;
- :mod:`.export`: a bag as one CSV per topic;
- :mod:`.animation`: the rig moving, from a bag, as a GIF;
- :mod:`.reevaluate`: a controller re-run open loop on a bag's samples.
"""
