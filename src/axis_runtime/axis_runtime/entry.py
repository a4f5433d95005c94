"""Console scripts of axis_runtime (setup.py): each runs its module's ``main``; a Ctrl-C during
the imports ends it quietly with status 130 (:mod:`axis_common.entry`)."""
from axis_common.entry import guarded

recorder_node = guarded("axis_runtime.recorder_node:main")
play = guarded("axis_runtime.playback:main")
param = guarded("axis_runtime.param_cli:main")
lifecycle = guarded("axis_runtime.lifecycle_cli:main")
live_bridge = guarded("axis_runtime.live_bridge:main")
composed_node = guarded("axis_runtime.composed:main")
launch = guarded("axis_runtime.launcher:main")
graph_agent = guarded("axis_runtime.graph_agent:main")
