"""Console scripts of reference_gen (setup.py): each runs its module's ``main``; a Ctrl-C during
the imports ends it quietly with status 130 (:mod:`axis_common.entry`)."""
from axis_common.entry import guarded

reference_node = guarded("reference_gen.reference_node:main")
