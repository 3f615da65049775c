import numpy as np
import pytest

pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")

from jifem import paper, plotting  # noqa: E402


def test_figures_render_and_save(tmp_path):
    x = np.linspace(0, 660, 11)
    figs = [
        plotting.plot_deflection(x, {"a": np.c_[x, -x]}, markers={"m": (x[::5], np.c_[x, x][::5])})[0],
        plotting.plot_layouts({k: paper.LAYOUTS[k] for k in ("C1", "C4")}, length=660, radius=13)[0],
        plotting.plot_convergence({"s": np.cumsum(np.random.rand(3, 20), axis=1)})[0],
        plotting.plot_error_distributions({"C3": np.random.rand(100) + 0.1})[0],
        plotting.plot_scaling([1, 10, 100], {"t": [1, 2, 3]}, xlabel="n", ylabel="s")[0],
    ]
    for i, fig in enumerate(figs):
        path = tmp_path / f"f{i}.png"
        plotting.save(fig, path)
        assert path.stat().st_size > 5000


def test_deflection_band_is_two_std_wide():
    """A band of std s around a curve y spans y - 2 s to y + 2 s in the curve's colour; a band
    without a curve is refused."""
    x = np.linspace(0, 660, 11)
    y, s = np.c_[-x / 100, x / 50], np.c_[0.1 + 0 * x, x / 1000]
    fig, axes = plotting.plot_deflection(x, {"iFEM": y, "ref": y}, bands={"iFEM": s})
    for k, ax in enumerate(axes):
        (poly,) = ax.collections
        verts = poly.get_paths()[0].vertices
        assert verts[:, 1].min() == pytest.approx((y[:, k] - 2 * s[:, k]).min())
        assert verts[:, 1].max() == pytest.approx((y[:, k] + 2 * s[:, k]).max())
        assert np.allclose(poly.get_facecolor()[0][:3],
                           matplotlib.colors.to_rgb(ax.lines[0].get_color()))
    import matplotlib.pyplot as plt
    plt.close(fig)
    with pytest.raises(ValueError, match="no curve"):
        plotting.plot_deflection(x, {"iFEM": y}, bands={"other": s})
