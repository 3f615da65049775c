"""The paper's data (Zhao et al., Sensors 2018), as docs/reference.md section 7 states it.

Lengths mm, forces N, moduli MPa. Layout rows are printed as (x/L, theta_deg, beta_deg); use
:func:`layout_sites` to get :class:`~jifem.sensors.Sites` in mm and rad (the only conversion).
"""

from __future__ import annotations

import types
from typing import TYPE_CHECKING

from jifem.names import DOF_NAMES

if TYPE_CHECKING:  # the constructors import JAX: imported where they are called
    from jifem.materials import Material
    from jifem.sections import CrossSection
    from jifem.sensors import Sites

__all__ = ["LENGTH", "RADIUS", "THICKNESS", "YOUNG", "POISSON", "SHEAR_MODULUS", "K2",
           "N_ELEMENTS", "material", "section", "LAYOUTS", "LAYOUT_ORDER", "LAYOUT_FORM",
           "PAPER_GAP", "layout_sites", "LOAD_CASES", "LOAD_CASE_NAMES", "PAPER_TIP",
           "PAPER_IFEM", "PAPER_IFEM", "PAPER_WORST", "PAPER_WORST", "PERTURBATION", "WING",
           "WING_TIP_KG", "WING_DISTRIBUTED_KG", "GRAVITY"]

#: The cantilever tube of Section 4.1.
LENGTH = 660.0  # mm
RADIUS = 13.0  # mm, outer
THICKNESS = 1.5  # mm
YOUNG = 75000.0  # MPa
POISSON = 0.3
SHEAR_MODULUS = YOUNG / 2.6  # MPa (= E / (2 (1 + nu)))
K2 = 0.531  # thin-walled tube
N_ELEMENTS = 200  # the paper's ANSYS reference mesh


def material() -> Material:
    """Aluminium alloy of the paper: E = 75 GPa, nu = 0.3, G = E / 2.6."""
    from jifem.materials import isotropic  # noqa: PLC0415

    return isotropic(YOUNG, POISSON, SHEAR_MODULUS)


def section() -> CrossSection:
    """Tube R = 13 mm, t = 1.5 mm, k^2 = 0.531."""
    from jifem.sections import tube  # noqa: PLC0415

    return tube(RADIUS, THICKNESS, K2)


#: Table 1 layouts, rows (x/L, theta_deg, beta_deg) in the paper's sensor order.
LAYOUTS = {
    "C1": ((0.5, -120, 0), (0.5, -120, 45), (0.5, 0, 0), (0.5, 0, 45), (0.5, 120, 0),
           (0.5, 120, 45)),
    "C2": ((0.33, -120, 45), (0.5, -120, 0), (0.5, -120, 45), (0.5, 0, 0), (0.5, 0, 45),
           (0.5, 120, 0), (0.5, 120, 45), (0.66, 120, 45)),
    "C3": ((0.2, -120, 0), (0.2, 0, 0), (0.2, 120, 0), (0.8, -120, 0), (0.8, 0, 45),
           (0.8, 120, 0)),
    "C4": ((0.2, -120, 0), (0.2, 0, 0), (0.2, 120, 0), (0.5, -120, 0), (0.5, 0, 0),
           (0.8, -120, 0), (0.8, 0, 45), (0.8, 120, 0)),
}

#: The paper's column order of the layouts in its tables (Tables 1-7).
LAYOUT_ORDER = ("C1", "C3", "C2", "C4")

#: Which section-strain form each layout is meant for ("end": 6 parameters, "distributed": 8).
LAYOUT_FORM = {"C1": "end", "C3": "end", "C2": "distributed", "C4": "distributed"}

#: The paper's Table 1 values of the eigenvalue gap f(A).
PAPER_GAP = {"C1": 1.07, "C3": 11.45, "C2": 1.09, "C4": 10.53}


def layout_sites(name: str, length: float = LENGTH) -> Sites:
    """Sites of a Table 1 layout (mm, rad), member 0.

    Raises:
      ValueError: on an unknown layout name.
    """
    if name not in LAYOUTS:
        raise ValueError(f"unknown layout {name!r}; choose from {sorted(LAYOUTS)}")
    from jifem.sensors import sites_from_degrees  # noqa: PLC0415

    return sites_from_degrees(LAYOUTS[name], length)


#: Load cases (docs/reference.md section 7). Forces in global axes (the tube runs along X from the clamp).
#: tip: force on the free end; per_node: force on each free node of the reference mesh;
#: point: extra forces at the nodes nearest to x/L.
LOAD_CASES = {
    "A": types.MappingProxyType({"tip": (0.0, -100.0, 80.0), "per_node": (0.0, 0.0, 0.0),
                                 "point": ()}),
    "B": types.MappingProxyType({"tip": (0.0, 0.0, 0.0), "per_node": (0.0, -1.0, 1.5),
                                 "point": ()}),
    "C": types.MappingProxyType({"tip": (0.0, 0.0, 0.0), "per_node": (0.0, 1.0, 0.0),
                                 "point": tuple((xl, (0.0, 0.0, 150.0))
                                                for xl in (0.245, 0.495, 0.745, 0.995))}),
}

#: What each load case is, and the paper's tables of it.
LOAD_CASE_NAMES = {"A": "end-node loads (Tables 2, 5)", "B": "uniform loads (Tables 3, 6)",
                   "C": "complex loads (Tables 4, 7)"}

#: The paper's ANSYS tip values (Tables 2-4), mm and rad.
PAPER_TIP = {
    "A": {"u": 0.0, "v": -14.74, "w": 11.79, "theta_x": 0.0, "theta_y": -0.03, "theta_z": -0.03},
    "B": {"u": 0.0, "v": -11.14, "w": 16.71, "theta_x": 0.0, "theta_y": -0.03, "theta_z": -0.02},
    "C": {"u": 0.0, "v": 11.13, "w": 44.35, "theta_x": 0.0, "theta_y": -0.09, "theta_z": 0.02},
}

#: The paper's iFEM tip values, noise-free (Tables 2-4): PAPER_IFEM[case][layout][dof].
PAPER_IFEM = {
    "A": {"C1": (0, -14.88, 11.90, 0, -0.03, -0.03), "C3": (0, -14.68, 11.74, 0, -0.03, -0.03),
          "C2": (0, -17.25, 14.80, 0, -0.03, -0.03), "C4": (0, -14.67, 11.74, 0, -0.03, -0.03)},
    "B": {"C1": (0, -9.46, 14.19, 0, -0.02, -0.02), "C3": (0, -11.2, 16.81, 0, -0.03, -0.02),
          "C2": (0, -15.56, 20.07, 0, -0.04, -0.03), "C4": (0, -11.05, 16.58, 0, -0.03, -0.02)},
    "C": {"C1": (0, 9.46, 36.04, 0, -0.07, 0.02), "C3": (0, 11.21, 44.41, 0, -0.09, 0.02),
          "C2": (0, 10.77, 45.13, 0, -0.1, 0.02), "C4": (0, 11.05, 43.91, 0, -0.09, 0.02)},
}
PAPER_IFEM = {c: {k: dict(zip(DOF_NAMES, v)) for k, v in d.items()} for c, d in PAPER_IFEM.items()}

#: The paper's worst-case tip values under perturbations (Tables 5-7): iFEM value per dof.
PAPER_WORST = {
    "A": {"C1": (0.04, 6.7, 50.37, 0, -0.03, -0.03), "C3": (0, -17.61, 7.91, 0, -0.02, -0.04),
          "C2": (0.04, -113.7, 154.58, 0, -0.38, -0.25), "C4": (0.11, -16.7, 12.85, 0, -0.02, -0.04)},
    "B": {"C1": (0, 5.89, 40.25, 0, -0.03, -0.01), "C3": (0.05, -15.64, 13.56, 0, -0.03, -0.03),
          "C2": (0, -93.11, 118.45, 0, -0.29, -0.20), "C4": (0.16, -13.48, 17.58, 0, -0.03, -0.03)},
    "C": {"C1": (0.06, 54.35, -12.94, 0, -0.06, 0.01), "C3": (0.26, 1.02, 36.47, -0.05, -0.08, -0.01),
          "C2": (0, -125.23, 342.9, 0, -0.87, -0.23), "C4": (0.04, -0.44, 40.95, 0, -0.09, 0)},
}
PAPER_WORST = {c: {k: dict(zip(DOF_NAMES, v)) for k, v in d.items()} for c, d in PAPER_WORST.items()}

#: Perturbation model of the robustness study (eq. 29): half-widths of the uniform misplacement
#: (x as a fraction of L, angles in degrees) and the noise level (3 sigma as a fraction of strain).
PERTURBATION = types.MappingProxyType(
    {"dx_over_L": 0.05, "dtheta_deg": 9.0, "dbeta_deg": 9.0, "noise_3sigma": 0.05})

#: Wing frame (Section 4.2, docs/reference.md section 7).
WING = types.MappingProxyType({
    "span": 2000.0, "n_sections": 3, "section_length": 666.0,
    "main_radius": 13.0, "rear_radius": 11.5, "thickness": 1.5,
})
#: Table 8 load steps, kg (end-node loads i-vi, uniformly distributed loads i-v).
WING_TIP_KG = (1.53, 2.22, 3.11, 4.05, 4.98, 5.57)
WING_DISTRIBUTED_KG = (1.19, 2.66, 3.64, 4.62, 6.02)
GRAVITY = 9.80665  # m/s^2: kg -> N
