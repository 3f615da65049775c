"""Wing frame study (paper Section 4.2, Tables 8-9) on our simulated two-spar frame."""

import jax
import numpy as np
import pytest

from jifem import paper
from jifem.studies import wing as ws
from jifem.uncertainty.statistics import rmsd

jax.config.update("jax_enable_x64", True)

STEPS = (ws.LOAD_STEPS[5], ws.LOAD_STEPS[-1])  # tip vi (5.57 kg), distributed v (6.02 kg)


@pytest.fixture(scope="module")
def study():
    return ws.make_wing_study(layouts=("C4",), elements_per_section=6)


@pytest.fixture(scope="module")
def result(study):
    return ws.run_wing(study, jax.random.key(0), n_draws=8, steps=STEPS)


def test_wing_sites_repeat_the_pattern_on_every_section(study):
    sites, form = ws.wing_sites("C4", study.inverse)
    assert form == "distributed" and sites.n_sites == 24
    np.testing.assert_array_equal(np.asarray(sites.member), np.repeat([0, 1, 2], 8))
    L = np.diff(np.asarray(study.inverse.frame.nodes)[:, 0])
    x_over_L = np.asarray(sites.x) / L[np.asarray(sites.member)]
    np.testing.assert_allclose(x_over_L, np.tile([r[0] for r in paper.LAYOUTS["C4"]], 3))
    s3, f3 = ws.wing_sites("C3", study.inverse)
    assert f3 == "end" and s3.n_sites == 18


def test_global_solve_beats_or_equals_sequential_noise_free(result):
    g, s = result.rmsd["C4", "global"], result.rmsd["C4", "sequential"]
    assert np.all(g <= s + 1e-9)
    # On the main spar (a chain clamped at the root) the two agree to round-off.
    np.testing.assert_allclose(g, s, atol=1e-9)
    gn, sn = result.rmsd_noisy["C4", "global"], result.rmsd_noisy["C4", "sequential"]
    np.testing.assert_allclose(gn, sn, rtol=1e-9, atol=1e-9)


def test_c4_reconstructs_the_tip_loaded_wing_exactly(result):
    # Between ribs the main spar carries end forces only: the distributed form spans them.
    assert result.rmsd["C4", "global"][0].max() < 1e-6 * np.abs(result.reference[0]).max()
    # Under the spread load (nodal forces) it is close, not exact.
    assert result.rmsd["C4", "global"][1, 1] < 1e-3 * np.abs(result.reference[1, :, 1]).max()


def test_noise_raises_the_rmsd(result):
    assert np.all(result.rmsd_noisy["C4", "global"][:, 1] > result.rmsd["C4", "global"][:, 1])
    assert result.n_draws == 8


def test_rmsd_is_eq_31():
    a = np.arange(48.0).reshape(16, 3)
    b = a + np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(rmsd(a, b), [0.0, 1.0, 2.0])


def test_maxima_are_the_signed_largest_deflection(result):
    v = result.reference[:, :, 1]
    np.testing.assert_allclose(result.max_reference[:, 1], v[np.arange(2), np.abs(v).argmax(1)])
    assert np.all(result.max_reference[:, 1] < 0)  # weight acts in -Y
    j = ws.wing_json(result)
    assert set(j["rmsd"]) == {"C4/global", "C4/sequential"}
