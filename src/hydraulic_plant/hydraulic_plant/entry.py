"""Console scripts of hydraulic_plant (setup.py): each runs its module's ``main``; a Ctrl-C during
the imports ends it quietly with status 130 (:mod:`axis_common.entry`)."""
from axis_common.entry import guarded

plant_node = guarded("hydraulic_plant.plant_node:main")
