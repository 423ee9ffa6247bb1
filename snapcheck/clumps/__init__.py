"""Star clumps: friends-of-friends groups and the clump catalogue (Ploeckinger et al. 2023, sec. 4).

Array level
    fof, relabel_groups, attach_to_nearest, gadget4_search_radius, NO_GROUP
Clump catalogue
    find_clumps, select_formed_stars, write_catalogue_csv, CATALOGUE_COLUMNS
Galaxy centre
    shrinking_sphere_centre
"""

from __future__ import annotations

from .catalogue import CATALOGUE_COLUMNS, find_clumps, select_formed_stars, write_catalogue_csv
from .centre import shrinking_sphere_centre
from .fof import NO_GROUP, attach_to_nearest, fof, gadget4_search_radius, relabel_groups

__all__ = [
    # array level
    "fof", "relabel_groups", "attach_to_nearest", "gadget4_search_radius", "NO_GROUP",
    # clump catalogue
    "find_clumps", "select_formed_stars", "write_catalogue_csv", "CATALOGUE_COLUMNS",
    # galaxy centre
    "shrinking_sphere_centre",
]
