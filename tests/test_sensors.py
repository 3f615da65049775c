import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem.sensors import make_sites, sites_from_degrees, strain_to_wavelength, strain_row, \
    wavelength_to_strain

R, NU = 13.0, 0.3


def _fields(x):
    """A smooth, arbitrary Timoshenko displacement field u, v, w, theta_x, theta_y, theta_z(x)."""
    return jnp.stack([1e-4 * x + 2e-7 * x**2, 3e-6 * x**2 - 1e-9 * x**3, -2e-6 * x**2 + 4e-9 * x**3,
                      5e-5 * x + 1e-8 * x**2, 4e-6 * x - 3e-9 * x**2, -6e-6 * x + 2e-9 * x**2])


def _section_strains(x):
    u, v, w, tx, ty, tz = _fields(x)
    d = jax.jacfwd(_fields)(x)
    return jnp.stack([d[0], d[4], -d[5], d[2] + ty, d[1] - tz, d[3]])


def _grating_strain_fd(x, theta, beta, h=1e-3):
    """Strain along the grating by central finite differences of the 3D displacement field."""

    def U(X):
        u, v, w, tx, ty, tz = _fields(X[0])
        y, z = X[1], X[2]
        return jnp.stack([u + z * ty - y * tz, v - z * tx, w + y * tx])

    p = jnp.array([x, R * jnp.cos(theta), R * jnp.sin(theta)])
    grad = jnp.stack([(U(p + h * e) - U(p - h * e)) / (2 * h) for e in jnp.eye(3)], axis=1)
    eps = 0.5 * (grad + grad.T)
    exx = eps[0, 0]
    tangent = jnp.array([0.0, -jnp.sin(theta), jnp.cos(theta)])
    gamma_xt = 2 * eps[0] @ tangent
    c, s = jnp.cos(beta), jnp.sin(beta)
    # hoop strain of the wall under uniaxial stress: -nu exx (not in the beam kinematics)
    return c * c * exx + s * s * (-NU * exx) + c * s * gamma_xt


@pytest.mark.parametrize("x,theta,beta", [(100.0, 0.3, 0.0), (250.0, -2.0, np.pi / 4),
                                          (400.0, 2.5, 0.6), (50.0, np.pi / 2, -0.9)])
def test_strain_row_matches_finite_differences_of_displacement_field(x, theta, beta):
    e = _section_strains(jnp.asarray(x))
    row = strain_row(theta, beta, R, NU)
    fd = _grating_strain_fd(jnp.asarray(x), theta, beta)
    np.testing.assert_allclose(row @ e, fd, rtol=1e-7, atol=1e-12)


def test_strain_row_closed_forms():
    th = jnp.linspace(-3, 3, 7)
    axial = strain_row(th, 0.0, R, NU)
    np.testing.assert_allclose(axial[:, 0], 1.0)
    np.testing.assert_allclose(axial[:, 1], R * np.sin(th))  # bending e2: z = R sin
    np.testing.assert_allclose(axial[:, 3:], 0.0)
    # pure torsion read at 45 degrees: eps = gamma / 2 = R e6 / 2
    tors = strain_row(th, np.pi / 4, R, NU)
    np.testing.assert_allclose(tors[:, 5], R / 2)
    # the e5 coefficient has the corrected minus sign
    np.testing.assert_allclose(tors[:, 4], -0.5 * np.sin(th))


def test_strain_row_vectorised_and_jittable():
    th, be = jnp.linspace(-3, 3, 12).reshape(3, 4), jnp.full((3, 4), 0.3)
    out = strain_row(th, be, R, NU)
    assert out.shape == (3, 4, 6)
    np.testing.assert_allclose(jax.jit(strain_row)(th, be, R, NU), out, rtol=1e-15)
    loop = np.stack([[strain_row(th[i, j], be[i, j], R, NU) for j in range(4)] for i in range(3)])
    np.testing.assert_allclose(out, loop, rtol=1e-15)


def test_wavelength_round_trip_and_temperature_reference():
    eps = jnp.array([1e-4, -2e-4, 5e-4])
    lam0 = jnp.array([1530.0, 1545.0, 1560.0])
    lam = strain_to_wavelength(eps, lam0)
    np.testing.assert_allclose(wavelength_to_strain(lam, lam0), eps, rtol=1e-10)
    # a uniform thermal shift seen by the strain-free reference grating cancels
    thermal = 10.0 * 1e-5  # relative shift dlambda / lambda
    ref0 = 1550.0
    lam_t = lam * (1 + thermal)
    got = wavelength_to_strain(lam_t, lam0, reference=ref0 * (1 + thermal), reference0=ref0)
    np.testing.assert_allclose(got, eps * (1 + thermal) + 0.0, rtol=1e-3)
    with pytest.raises(ValueError, match="reference0"):
        wavelength_to_strain(lam, lam0, reference=ref0)


def test_sites_builders():
    s = sites_from_degrees([(0.5, -120, 45), (0.2, 0, 0)], 660.0)
    np.testing.assert_allclose(s.x, [330.0, 132.0])
    np.testing.assert_allclose(s.theta, np.deg2rad([-120, 0]))
    assert s.n_sites == 2
    with pytest.raises(ValueError):
        make_sites([1.0, 2.0], [0.0], [0.0, 0.0])
