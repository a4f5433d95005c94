"""Console scripts of ppc_controller (setup.py): each runs its module's ``main``; a Ctrl-C during
the imports ends it quietly with status 130 (:mod:`axis_common.entry`)."""
from axis_common.entry import guarded

controller_node = guarded("ppc_controller.controller_node:main")
