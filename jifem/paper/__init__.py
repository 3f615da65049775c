"""The paper (Zhao et al., Sensors 2018): its data and its structures.

:mod:`jifem.paper.constants` holds the data (geometry, material, layouts C1-C4, load cases, the
paper's tables); every public name of it is re-exported here (``paper.LENGTH``, ``paper.section()``,
``paper.LAYOUTS``). :mod:`jifem.paper.structures` builds the cantilever and wing frames, forward
meshes and inverse frames; :mod:`jifem.paper.reference` the cantilever's forward reference.
"""

from jifem._lazy import lazy_exports as _lazy_exports

#: Every public name and where it lives; imported on first use (jifem._lazy).
_EXPORTS = {
    "GRAVITY": "jifem.paper.constants:GRAVITY",
    "K2": "jifem.paper.constants:K2",
    "LAYOUTS": "jifem.paper.constants:LAYOUTS",
    "LAYOUT_FORM": "jifem.paper.constants:LAYOUT_FORM",
    "LAYOUT_ORDER": "jifem.paper.constants:LAYOUT_ORDER",
    "LENGTH": "jifem.paper.constants:LENGTH",
    "LOAD_CASES": "jifem.paper.constants:LOAD_CASES",
    "LOAD_CASE_NAMES": "jifem.paper.constants:LOAD_CASE_NAMES",
    "N_ELEMENTS": "jifem.paper.constants:N_ELEMENTS",
    "PAPER_GAP": "jifem.paper.constants:PAPER_GAP",
    "PAPER_IFEM": "jifem.paper.constants:PAPER_IFEM",
    "PAPER_TIP": "jifem.paper.constants:PAPER_TIP",
    "PAPER_WORST": "jifem.paper.constants:PAPER_WORST",
    "PERTURBATION": "jifem.paper.constants:PERTURBATION",
    "POISSON": "jifem.paper.constants:POISSON",
    "RADIUS": "jifem.paper.constants:RADIUS",
    "SHEAR_MODULUS": "jifem.paper.constants:SHEAR_MODULUS",
    "THICKNESS": "jifem.paper.constants:THICKNESS",
    "WING": "jifem.paper.constants:WING",
    "WING_DISTRIBUTED_KG": "jifem.paper.constants:WING_DISTRIBUTED_KG",
    "WING_TIP_KG": "jifem.paper.constants:WING_TIP_KG",
    "YOUNG": "jifem.paper.constants:YOUNG",
    "layout_sites": "jifem.paper.constants:layout_sites",
    "material": "jifem.paper.constants:material",
    "section": "jifem.paper.constants:section",
    "CantileverReference": "jifem.paper.reference:CantileverReference",
    "cantilever_reference": "jifem.paper.reference:cantilever_reference",
    "Wing": "jifem.paper.structures:Wing",
    "WingInverse": "jifem.paper.structures:WingInverse",
    "cantilever_inverse_frame": "jifem.paper.structures:cantilever_inverse_frame",
    "cantilever_loads": "jifem.paper.structures:cantilever_loads",
    "paper_cantilever": "jifem.paper.structures:paper_cantilever",
    "wing_frame": "jifem.paper.structures:wing_frame",
    "wing_inverse_frame": "jifem.paper.structures:wing_inverse_frame",
    "wing_loads": "jifem.paper.structures:wing_loads",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)
