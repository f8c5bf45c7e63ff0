"""``experiment all`` in quick mode: PNG figures that open, a Markdown report, JSON-able numbers."""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from symmo.errors import UnknownNameError
from symmo.experiments import EXPERIMENTS, kinetic_energy, run_experiment

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_quick_report_writes_figures_and_markdown(tmp_path, monkeypatch):
    # One start and one target keep the kinetic-energy part of the quick run short.
    monkeypatch.setattr(kinetic_energy, "STARTS", kinetic_energy.STARTS[:1])
    monkeypatch.setattr(kinetic_energy, "TARGETS", kinetic_energy.TARGETS[:1])
    lines = []
    out = run_experiment("all", tmp_path / "out", quick=True, progress=lines.append)
    json.dumps(out)  # prints well as JSON
    assert lines  # progress went to the callback
    for name in ("hessian_convergence.png", "kinetic_energy.png"):
        path = tmp_path / "out" / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        image = mpimg.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 300
    hc = out["hessian-convergence"]
    assert abs(hc["velocity"]["slope"] - 2) < 0.2 and abs(hc["acceleration"]["slope"] - 4) < 0.4
    ke = out["kinetic-energy"]
    # measured energies (the normalised curve is 1 and 0 at its ends by construction)
    energy = np.asarray(ke["exact"]["energy"])  # trials x nonzero weights
    assert np.all(energy[:, -1] < 0.9 * np.asarray(ke["weight0_energy_al_gn"])), energy  # measured: 0.76
    assert 0.0 < ke["exact"]["normalised_mean"][1] < 1.0
    assert out["system"]["al_gn_all_converged_and_feasible"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "![](hessian_convergence.png)" in report and "| grasp_cylinder | al-gn | converged |" in report
    assert set(EXPERIMENTS) >= {"hessian-convergence", "kinetic-energy", "system", "all"}


def test_unknown_experiment_is_rejected(tmp_path):
    with pytest.raises(UnknownNameError, match="hessian-convergence"):
        run_experiment("hessian", tmp_path)
