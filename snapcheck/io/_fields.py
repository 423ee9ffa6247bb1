"""Name tables for snapshot readers: pure data, no logic beyond snake_case.

Particle types per code, and the small alias table that maps each code's dataset names onto
snapcheck's cross-code attribute names (Gadget ``Density`` and SWIFT ``Densities`` are both
``densities``). Every other dataset keeps its own name, converted to snake_case by
:func:`snake_case`, so a field the table does not know still shows up.
"""

from __future__ import annotations

import re

__all__ = ["PART_TYPE_NAMES", "ALIASES", "snake_case", "attribute_name"]

PART_TYPE_NAMES = {
    "SWIFT": {0: "gas", 1: "dark_matter", 2: "dark_matter_background", 3: "sinks", 4: "stars",
              5: "black_holes", 6: "neutrinos"},
    "Gadget": {0: "gas", 1: "dark_matter", 2: "type2", 3: "type3", 4: "stars", 5: "black_holes"},
}
"""PartTypeN index -> ParticleSet name. "Gadget" covers Gadget-2/3/4, EAGLE, GIZMO and Arepo."""

ALIASES = {
    # positions, velocities, masses, identifiers
    "Coordinates": "coordinates",
    "Velocities": "velocities",
    "Velocity": "velocities",          # EAGLE
    "Masses": "masses",
    "Mass": "masses",                  # EAGLE
    "ParticleIDs": "particle_ids",
    "ParticleIDGenerationNumber": "particle_id_generation_numbers",
    "ParticleChildIDsNumber": "particle_child_id_numbers",   # GIZMO: per particle, plural like the others
    # SPH
    "Density": "densities",
    "Densities": "densities",
    "SmoothingLengths": "smoothing_lengths",   # SWIFT: h
    "SmoothingLength": "kernel_support",       # Gadget/EAGLE/GIZMO: the support H
    "InternalEnergy": "internal_energies",
    "InternalEnergies": "internal_energies",
    "Temperature": "temperatures",
    "Temperatures": "temperatures",
    "Pressure": "pressures",
    "Pressures": "pressures",
    "Entropy": "entropies",
    "Entropies": "entropies",
    "Potential": "potentials",
    "Potentials": "potentials",
    "ElectronAbundance": "electron_abundances",
    "NeutralHydrogenAbundance": "neutral_hydrogen_abundances",
    "StarFormationRate": "star_formation_rates",
    "StarFormationRates": "star_formation_rates",
    "Metallicity": "metallicities",
    "Metallicities": "metallicities",
    "GFM_Metals": "element_mass_fractions",
    "GFM_Metallicity": "metallicities",
    "ElementMassFractions": "element_mass_fractions",
    # stars
    "BirthTimes": "birth_times",
    "BirthScaleFactors": "birth_scale_factors",
    "InitialMass": "initial_masses",
    "InitialMasses": "initial_masses",
    "GFM_InitialMass": "initial_masses",
    # "StellarFormationTime" / "GFM_StellarFormationTime" depend on the run (scale factor in
    # cosmological runs, time otherwise): the readers resolve them.
}
"""File dataset name -> snapcheck attribute name, where the snake_case name would differ across codes."""

_CAMEL_1 = re.compile(r"(.)([A-Z][a-z]+)")
_CAMEL_2 = re.compile(r"([a-z0-9])([A-Z])")


def snake_case(name: str) -> str:
    """Turn a CamelCase dataset name (or a nested path) into a snake_case identifier.

    Examples
    --------
    >>> snake_case("VelocityDivergenceTimeDifferentials")
    'velocity_divergence_time_differentials'
    >>> snake_case("ElementAbundance/Hydrogen")
    'element_abundance_hydrogen'
    >>> snake_case("FOFGroupIDs")
    'fof_group_ids'
    """
    text = name.replace("IDs", "Ids").replace("/", "_").replace("-", "_").replace(" ", "_")
    text = _CAMEL_1.sub(r"\1_\2", text)
    text = _CAMEL_2.sub(r"\1_\2", text)
    text = re.sub(r"[^0-9a-zA-Z_]", "_", text).lower()
    text = re.sub(r"_+", "_", text).strip("_")
    if text and text[0].isdigit():
        text = "f_" + text
    return text


def attribute_name(dataset: str) -> str:
    """Snapcheck's attribute name for a dataset: the alias when there is one, else snake_case."""
    return ALIASES.get(dataset, snake_case(dataset))


GADGET_CONVENTIONS = {
    # name: (length, mass, velocity exponents of the code units; a exponent; h exponent)
    "Coordinates": (1, 0, 0, 1.0, -1.0),
    "Velocities": (0, 0, 1, 0.5, 0.0),
    "Velocity": (0, 0, 1, 0.5, 0.0),
    "Masses": (0, 1, 0, 0.0, -1.0),
    "Mass": (0, 1, 0, 0.0, -1.0),
    "InitialMass": (0, 1, 0, 0.0, -1.0),
    "GFM_InitialMass": (0, 1, 0, 0.0, -1.0),
    "Density": (-3, 1, 0, -3.0, 2.0),
    "SmoothingLength": (1, 0, 0, 1.0, -1.0),
    "InternalEnergy": (0, 0, 2, 0.0, 0.0),
    "Pressure": (-3, 1, 2, -3.0, 2.0),
    "Potential": (0, 0, 2, -1.0, 0.0),
}
"""Gadget-2 code-unit conventions, for files that carry no per-field unit attributes.

Positions are comoving in UnitLength/h, velocities are stored as v_peculiar / sqrt(a), masses in
UnitMass/h, densities comoving (a^-3 h^2); internal energy per unit mass is physical. The a and
h exponents apply only in cosmological runs.
"""

DIMENSIONLESS_FIELDS = ("ParticleIDs", "ElectronAbundance", "NeutralHydrogenAbundance", "Metallicity",
                        "GFM_Metals", "GFM_Metallicity", "ElementAbundance", "SmoothedElementAbundance",
                        "SmoothedMetallicity", "HydrogenAbundance")
"""Datasets (or group prefixes) that are pure numbers in every Gadget-family code."""
