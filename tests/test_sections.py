import math

import pytest

from jifem.materials import isotropic
from jifem.sections import K2_SOLID, K2_THICK_TUBE, K2_THIN_TUBE, solid_circle, tube


def test_tube_properties_match_closed_forms():
    R, t = 13.0, 1.5
    s = tube(R, t)
    ri = R - t
    assert s.A == pytest.approx(math.pi * (R**2 - ri**2), rel=1e-14)
    assert s.Iy == pytest.approx(math.pi * (R**4 - ri**4) / 4, rel=1e-14)
    assert s.Iz == s.Iy and s.J == pytest.approx(2 * s.Iy, rel=1e-14)
    assert s.r_mean == pytest.approx(R - t / 2)
    # thin-wall limits: A ~ 2 pi r t, I ~ pi r^3 t
    thin = tube(100.0, 0.01)
    r = thin.r_mean
    assert thin.A == pytest.approx(2 * math.pi * r * 0.01, rel=1e-9)
    assert thin.Iy == pytest.approx(math.pi * r**3 * 0.01, rel=1e-4)


def test_shear_factor_defaults_and_override():
    assert tube(13, 1.5).k2y == K2_THIN_TUBE
    assert tube(13, 6).k2z == K2_THICK_TUBE
    assert tube(13, 1.5, k2=0.5).k2y == 0.5
    assert solid_circle(5).k2y == K2_SOLID


def test_solid_circle_properties():
    s = solid_circle(5.0)
    assert s.A == pytest.approx(math.pi * 25)
    assert s.Iy == pytest.approx(math.pi * 625 / 4)
    assert s.J == pytest.approx(math.pi * 625 / 2)


@pytest.mark.parametrize("R,t", [(13, 13), (13, 14), (-1, 0.5), (13, 0), (13, -1), (float("nan"), 1)])
def test_invalid_tube_raises(R, t):
    with pytest.raises(ValueError):
        tube(R, t)


@pytest.mark.parametrize("nu", [-1.0, 0.5, 0.7, -2])
def test_invalid_poisson_raises(nu):
    with pytest.raises(ValueError, match="Poisson"):
        isotropic(70000, nu)


def test_material_shear_modulus():
    assert isotropic(75000, 0.3).G == pytest.approx(75000 / 2.6)
    assert isotropic(75000, 0.3, G=1000).G == 1000
    with pytest.raises(ValueError):
        isotropic(-1, 0.3)
