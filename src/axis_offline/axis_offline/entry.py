"""Console scripts of axis_offline (setup.py): each runs its module's ``main``; a Ctrl-C during
the imports ends it quietly with status 130 (:mod:`axis_common.entry`)."""
from axis_common.entry import guarded

simulate = guarded("axis_offline.simulate_cli:main")
study = guarded("axis_offline.study_cli:main")
report = guarded("axis_offline.report:main")
tune = guarded("axis_offline.tuning:main")
reproduce = guarded("axis_offline.reproduction:main")
