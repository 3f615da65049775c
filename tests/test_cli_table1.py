import json

import numpy as np

from jifem import paper
from jifem.cli import main


def test_table1_json_interface(capsys):
    assert main(["table1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    units = out.pop("units")
    assert sorted(out) == ["C1", "C2", "C3", "C4"]
    assert units["length"] == "mm" and set(units) >= {"gap", "cond", "cond_scaled", "eigenvalues"}
    for name, row in out.items():
        assert {"gap", "cond", "eigenvalues"} <= set(row)
        ev = np.array(row["eigenvalues"])
        assert ev.shape == (len(paper.LAYOUTS[name]), 2)
        w = ev[:, 0] + 1j * ev[:, 1]
        d = np.abs(w[:, None] - w[None])
        d[np.diag_indices(len(w))] = np.inf
        assert d.min() == np.float64(row["gap"]) or abs(d.min() - row["gap"]) < 1e-9 * row["gap"]
    # the optimised layouts beat the literature ones on the paper's own criterion
    assert out["C3"]["gap"] > 5 * out["C1"]["gap"]
    assert out["C4"]["gap"] > 2 * out["C2"]["gap"]


def test_table1_text(capsys):
    assert main(["table1"]) == 0
    text = capsys.readouterr().out
    assert "C4" in text and "paper gap" in text
