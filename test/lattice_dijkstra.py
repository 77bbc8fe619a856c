"""The lattice optimum for the tests: a re-export of :mod:`neurodyn_nav.core.lattice_optimum`."""

from neurodyn_nav.core.lattice_optimum import reverse_share, shortest_path  # noqa: F401
from neurodyn_nav.core.lattice_optimum import shortest_path_length  # noqa: F401
