"""symmo.apps.diagnose: unit spectra where GN is exact, the paper's block measure, the frequency split,
the banded and ARPACK paths against dense LAPACK, the lifts' smooth-mode disagreement, the plot,
and the command line (exit 2 with one line on bad input)."""

import json
import textwrap

import matplotlib.image as mpimg
import numpy as np
import pytest
import scipy.sparse as sp

from symmo.apps import diagnose as dg
from symmo.cli import main as cli
from symmo.errors import SpecError
from symmo.experiments import hessian_convergence as hc
from symmo.experiments import kinetic_energy as ke
from symmo.io.result_file import load_result_file, save_result_file
from symmo.linalg import pencils
from symmo.model.robot import load_robot
from symmo.problem import Problem
from symmo.solvers import solve
from symmo.terms.derivatives import SquaredDerivative
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy


@pytest.fixture(scope="module")
def rb():
    return load_robot("apollo")


@pytest.fixture(scope="module")
def lift():
    from problems import build_problem

    nlp = build_problem("lift_cylinder").build(evaluator="reference")
    return nlp, solve(nlp, "al-gn")


def test_linear_task_map_gives_unit_generalised_eigenvalues(rb, monkeypatch):
    T = 12
    prob = Problem(rb, T, 0.1, ke.STARTS[0], terms=[SquaredDerivative(rb.identity(), (1, 2), label="smooth")])
    nlp = prob.build(evaluator="reference")
    x = np.tile(ke.STARTS[0], T + 1) + 0.3 * np.random.default_rng(0).standard_normal(nlp.n)
    h, g = (nlp.hessian(x, kind).toarray() for kind in ("exact", "gauss_newton"))
    np.testing.assert_allclose(h, g, atol=1e-10 * np.abs(g).max())  # closed form: D^T W D both
    report = dg.diagnose(prob, x)
    total = report["total"]
    assert total["min_generalised_eigenvalue"] == pytest.approx(1.0, abs=1e-9)
    assert total["max_generalised_eigenvalue"] == pytest.approx(1.0, abs=1e-9)
    for band in total["bands"]:
        assert band["min"] == pytest.approx(1.0, abs=1e-9) and band["max"] == pytest.approx(1.0, abs=1e-9)
    assert total["block_measure"]["max"] < 1e-12
    assert total["exact_negative_eigenvalues"]["count"] == 0
    assert report["terms"]["smooth"]["identical"] and not report["terms"]["smooth"]["flagged"]
    assert report["recommendation"]["solver"] == "al-gn"
    assert "lies in [1, 1]" in report["recommendation"]["sentence"]
    monkeypatch.setattr(pencils, "DENSE_MAX", 0)  # the ARPACK path says the same
    arpack = dg.diagnose(prob, x, terms=False)["total"]
    assert arpack["min_generalised_eigenvalue"] == pytest.approx(1.0, abs=1e-8)
    assert arpack["max_generalised_eigenvalue"] == pytest.approx(1.0, abs=1e-8)


#: Ratio of the block measure at dt = 0.05 and 0.025 on the same times; theory 2^(2k) = 4 and 16
#: asymptotically (the acceleration's is not yet asymptotic at dt = 0.05: measured 4.05 and 10.3).
HALVING_RATIO = {1: (3.5, 4.5), 2: (8.0, 17.0)}


def _sine_block_measure(rb, k: int, dt: float):
    T = int(round(1.0 / dt))
    times = dt * np.arange(T + 2)
    q = hc.joint_trajectory(times, rb.nq)
    term = SquaredDerivative(rb.position(hc.FRAME), (k,), 1.0, label="fk")
    report = dg.diagnose(Problem(rb, T, dt, q[0], terms=[term], name="sine"), q[1:])
    return times, report["terms"]["fk"]["block_measure"]["per_step"]


@pytest.mark.parametrize("name", list(hc.ORDERS))
def test_block_measure_matches_the_hessian_convergence_experiment(rb, name):
    k, dt = hc.ORDERS[name], 0.05
    times, per_step = _sine_block_measure(rb, k, dt)
    blocks, _, w = hc.nlp_blocks(rb, k, dt)
    scale = hc.scale_factor(k, dt)
    for s in range(w, len(times) - w):  # steps whose cliques lie inside the horizon
        he, hg = (scale * b for b in blocks(times[s]))
        assert per_step[s - 1] == pytest.approx(np.linalg.norm(he - hg) / np.linalg.norm(he), rel=1e-8)
    _, half = _sine_block_measure(rb, k, dt / 2)
    same_times = np.linspace(0.2, 0.8, 7)
    coarse = np.mean([per_step[int(round(t / dt)) - 1] for t in same_times])
    fine = np.mean([half[int(round(t / (dt / 2))) - 1] for t in same_times])
    lo, hi = HALVING_RATIO[k]
    assert lo < coarse / fine < hi


def test_total_agrees_with_the_kinetic_energy_curvature_diagnostics(rb):
    nlp = ke.reach_problem(rb, ke.TARGETS[1], 8, 0.1, energy=KineticEnergy(rb, 10.0)).build(
        evaluator="reference"
    )
    r = solve(nlp, "al-exact", x0=np.tile(ke.STARTS[0], nlp.n_blocks), params={"q0": ke.STARTS[0]})
    theirs = ke.curvature_diagnostics(r.nlp, r.x)
    ours = dg.diagnose(r.nlp, r.x)
    for key in ("min_generalised_eigenvalue", "max_generalised_eigenvalue"):
        assert ours["total"][key] == pytest.approx(theirs[key], rel=1e-8)
    assert ours["total"]["block_measure"]["mean"] == pytest.approx(
        theirs["block_frobenius_error_mean"], rel=1e-10
    )
    assert ours["total"]["block_measure"]["max"] == pytest.approx(
        theirs["block_frobenius_error_max"], rel=1e-10
    )
    assert ours["terms_sum_relative_error"] < 1e-10  # the per-term Hessians add up to the total
    # only the energy's Hessians differ, so "GN plus its exact curvature" is al-exact itself
    assert [k for k, row in ours["terms"].items() if not row["identical"]] == ["kinetic_energy"]
    expected = "al-gn" if ours["total"]["rate"] <= dg.RATE_OK else "al-exact"
    assert ours["recommendation"]["solver"] == expected


@pytest.mark.parametrize("k", [0, 1])
def test_a_smooth_mode_lands_in_the_lowest_band(k):
    n_steps, d = 31, 8
    v = np.zeros((n_steps, d))
    v[:, 3] = dg.dct_basis(n_steps)[k]
    shares = dg.band_shares(v.ravel(), n_steps, d)
    assert shares[0] == pytest.approx(1.0, abs=1e-12) and sum(shares[1:]) < 1e-12
    # a pencil disagreeing only along that mode: the lowest band shows it, the others are exact
    u = v.ravel()
    split = dg.frequency_split(np.eye(u.size) + 2.0 * np.outer(u, u), sp.identity(u.size), n_steps, d)
    assert split[0]["min"] == pytest.approx(1.0) and split[0]["max"] == pytest.approx(3.0)
    for band in split[1:]:
        assert band["min"] == pytest.approx(1.0) and band["max"] == pytest.approx(1.0)
    ramp = np.zeros((n_steps, d))
    ramp[:, 2] = np.linspace(0.0, 1.0, n_steps)  # smooth but not one mode
    assert dg.band_shares(ramp.ravel(), n_steps, d)[0] > 0.99


def test_banded_and_arpack_solvers_against_dense_lapack(monkeypatch):
    rng = np.random.default_rng(3)
    n, b = 160, 6
    offsets = range(-b, b + 1)
    a = sp.diags([rng.standard_normal(n - abs(o)) for o in offsets], list(offsets)).toarray()
    a = a + a.T
    m = sp.diags([rng.standard_normal(n - abs(o)) for o in offsets], list(offsets)).toarray()
    m = m @ m.T + 0.5 * np.eye(n)
    vals = np.linalg.eigvalsh(a)
    neg = dg.negative_curvature(sp.csc_matrix(a))
    assert neg["count"] == int((vals < 0).sum()) > 0
    assert neg["most_negative"] == pytest.approx(vals[0]) and neg["largest"] == pytest.approx(vals[-1])
    l_inv = np.linalg.inv(np.linalg.cholesky(m))
    pencil = np.linalg.eigvalsh(l_inv @ a @ l_inv.T)
    monkeypatch.setattr(pencils, "DENSE_MAX", 0)
    lo, hi, v_lo, v_hi = pencils.generalised_extremes(sp.csc_matrix(a), sp.csc_matrix(m))
    assert (lo, hi) == (pytest.approx(pencil[0], rel=1e-8), pytest.approx(pencil[-1], rel=1e-8))
    np.testing.assert_allclose(a @ v_hi, hi * (m @ v_hi), atol=1e-6 * np.abs(a @ v_hi).max())
    with pytest.raises(np.linalg.LinAlgError):
        pencils.generalised_extremes(sp.csc_matrix(m), sp.csc_matrix(a))  # a is indefinite: no metric


def test_lift_disagreement_is_smooth_and_comes_from_the_lift_potential(lift, monkeypatch):
    nlp, r = lift
    report = dg.diagnose(nlp, r.x, lam_g=r.lam_g, lam_h=r.lam_h)
    total = report["total"]
    assert total["block_measure"]["mean"] < 1e-3  # the theorem's measure says GN is accurate...
    assert total["rate"] > 1.0  # ...yet some direction has twice the modelled curvature
    assert total["bands"][0]["max"] > 1.5 and abs(total["bands"][-1]["max"] - 1.0) < 1e-3
    assert total["worst_mode"]["band_share"][0] > 0.9
    lift_term = report["terms"]["lift"]
    assert lift_term["flagged"] and lift_term["block_measure"]["mean"] == pytest.approx(1.0)  # GN block 0
    assert report["recommendation"]["solver"] == "al-gn+exact:lift"
    assert lift_term["hybrid"]["rate"] < 0.1 and lift_term["hybrid"]["model_positive_definite"]
    assert report["terms_sum_relative_error"] < 1e-10
    monkeypatch.setattr(pencils, "DENSE_MAX", 10**6)  # the dense path agrees with ARPACK's
    dense = dg.diagnose(nlp, r.x, terms=False)["total"]
    for key in dg.EIGEN_KEYS:
        assert dense[key] == pytest.approx(total[key], rel=1e-8)


def test_the_plot_has_one_panel_per_differing_term(lift, tmp_path):
    from viz.diagnose_plot import diagnosis_figure, plot_diagnosis

    nlp, r = lift
    report = {**dg.diagnose(nlp, r.x), "at": "solution"}
    differing = sum(not row["identical"] for row in report["terms"].values())
    fig = diagnosis_figure(report)
    assert sum(ax.get_visible() for ax in fig.axes) == 1 + differing
    image = mpimg.imread(plot_diagnosis(report, tmp_path / "diag.png"))
    assert image.shape[0] > 100 and image.shape[1] > 300


def test_a_term_without_exact_hessian_is_named(rb):
    prob = Problem(rb, 5, 0.1, ke.STARTS[0], terms=[CholeskyKineticEnergy(rb, 1.0, label="chol_energy")])
    with pytest.raises(SpecError, match='"chol_energy"'):
        dg.diagnose(prob)


# --- the command line ----------------------------------------------------------------------------
@pytest.fixture
def run_cli(capsys):
    """symmo.cli.main.main's diagnose subcommand."""

    def run(*argv):
        rc = cli.main(["diagnose", *map(str, argv)])
        out, err = capsys.readouterr()
        return rc, out, err

    return run


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("diag") / "grasp.npz"
    assert cli.main(["solve", "grasp_cylinder", "--evaluator", "reference", "-o", str(path)]) == 0
    return path


def test_cli_json_on_a_result_file_matches_the_library(run_cli, result_file, tmp_path):
    rc, out, err = run_cli(result_file, "--problem", "grasp_cylinder", "--json", "--plot", tmp_path / "d.png")
    assert rc == 0, err
    report = json.loads(out)
    assert report["at"] == "stored trajectory" and (tmp_path / "d.png").stat().st_size > 0
    rf = load_result_file(result_file)
    from symmo.io.spec import problem_from_dict
    from symmo.model.robot import Robot

    direct = dg.diagnose(problem_from_dict(rf.spec, Robot.from_urdf_string(rf.urdf)), rf.q[1:])
    for key in dg.EIGEN_KEYS:
        assert report["total"][key] == pytest.approx(direct["total"][key], rel=1e-10)
        assert report["terms"]["kinetic_energy"][key] == pytest.approx(direct["terms"]["kinetic_energy"][key])
    assert report["recommendation"] == direct["recommendation"]


def _cholesky_spec(tmp_path):
    path = tmp_path / "chol_spec.py"
    path.write_text(
        textwrap.dedent(
            """
            from symmo.experiments.kinetic_energy import STARTS
            from symmo.problem import Problem
            from symmo.model.robot import load_robot
            from symmo.terms.energy import CholeskyKineticEnergy

            DESCRIPTION = "a Cholesky energy"

            def build():
                rb = load_robot("apollo")
                return Problem(rb, 5, 0.1, STARTS[0], terms=[CholeskyKineticEnergy(rb, label="chol_energy")])
            """
        )
    )
    return path


def _other_robot(result_file, tmp_path):
    rf = load_result_file(result_file)
    path = tmp_path / "other_robot.npz"
    urdf = rf.urdf.replace('<robot name="apollo"', '<robot name="apollo_copy"', 1)
    assert urdf != rf.urdf
    save_result_file(path, q=rf.q, dt=rf.dt, urdf=urdf, spec=rf.spec)
    return path


@pytest.mark.parametrize(
    "case, fragment",
    [
        ("other_problem", 'not of "lift_cylinder"'),
        ("other_robot", "URDF differs"),
        ("problem_with_problem", "--problem checks a result file"),
        ("cholesky", '"chol_energy"'),
        ("bad_plot", 'its ending must be .png or .pdf or .svg; got ".txt"'),
        ("missing", "does not exist"),
        ("unknown", 'Unknown problem "no_such_problem"'),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(run_cli, result_file, tmp_path, case, fragment):
    argv = {
        "other_problem": lambda: [result_file, "--problem", "lift_cylinder"],
        "other_robot": lambda: [_other_robot(result_file, tmp_path), "--problem", "grasp_cylinder"],
        "problem_with_problem": lambda: ["grasp_cylinder", "--problem", "lift_cylinder"],
        "cholesky": lambda: [_cholesky_spec(tmp_path)],
        "bad_plot": lambda: ["grasp_cylinder", "--plot", tmp_path / "d.txt"],
        "missing": lambda: [tmp_path / "missing.npz"],
        "unknown": lambda: ["no_such_problem"],
    }[case]()
    rc, out, err = run_cli(*argv)
    assert rc == 2 and out == ""
    assert err.startswith("symmo: error:") and err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err
