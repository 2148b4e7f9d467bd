"""The command line: paper figures and the benchmark run end to end (reduced size)."""

import json

import pandas as pd
import pytest

from experiments import paper_figures
from experiments.cli import main


def test_paper_figures_end_to_end(tmp_path, capsys):
    out = tmp_path / "pf"
    assert main(["paper-figures", "--out", str(out), "--cells", "40",
                 "--contact-lengths", "6"]) == 0
    for fig in ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8"):
        png = out / f"{fig}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["errors"]
    cases = summary["cases"]
    assert len(cases) == 2 + 2 + 2 + 2 + 4 + 4 + 4
    # every case reaches 95 % of its steady longitudinal or lateral force
    for key, c in cases.items():
        r = c["reach95_contact_lengths"]
        assert (r["Fx"] or r["Fy"]) is not None, key
    # The brush with flexible carcass relaxes more slowly laterally (softer carcass).
    assert cases["fig2_lateral"]["reach95_contact_lengths"]["Fy"] > \
        cases["fig2_longitudinal"]["reach95_contact_lengths"]["Fx"]
    df = pd.read_csv(out / "fig2_lateral.csv")
    assert list(df.columns) == ["s_m", "Fx_N", "Fy_N", "Mz_Nm", "delta_x_m", "delta_y_m"]
    assert "[paper-figures] fig8" in capsys.readouterr().out


def test_first_reach_interpolates():
    import numpy as np

    s = np.array([0.0, 1.0, 2.0])
    assert paper_figures.first_reach(s, np.array([0.0, 0.9, 1.0]), 1.0) == pytest.approx(1.5)
    assert paper_figures.first_reach(s, np.array([0.0, 0.1, 0.2]), 1.0) is None
    assert paper_figures.first_reach(s, np.array([0.0, -0.5, -1.0]), -1.0) == pytest.approx(1.9)


def test_benchmark_runs_at_reduced_size(tmp_path):
    out = tmp_path / "bench"
    assert main(["bench-distributed", "--out", str(out), "--repeat", "4", "--cells", "25", "50"]) == 0
    data = json.loads((out / "bench_distributed.json").read_text())
    rows = data["rows"]
    assert {r["case"] for r in rows} == {"brush_fig2_flexible", "brush_fig4_limited",
                                         "lugre_fig6_caseI", "lugre_fig6_caseII"}
    for case in {r["case"] for r in rows}:
        e25, e50 = (max(r["err_Fx"], r["err_Fy"]) for r in rows if r["case"] == case)
        assert e50 < e25  # refinement reduces the error in every case
    assert (out / "bench_distributed.csv").exists() and (out / "bench_distributed.png").exists()


def test_cli_rejects_bad_options(capsys):
    with pytest.raises(SystemExit):
        main(["paper-figures", "--cells", "2"])
    assert "at least 4" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fly"])
    assert main(["paper-figures", "--contact-lengths", "2"]) == 2


def test_tyre_curves_and_compare_tyres_end_to_end(tmp_path):
    out = tmp_path / "curves"
    assert main(["tyre-curves", "--out", str(out)]) == 0
    df = pd.read_csv(out / "tyre_curves.csv")
    assert set(df.columns) == {"model", "sigma", "Fx_N", "Fy_N", "Mz_Nm"}
    lugre = df[df.model == "distributed LuGre (steady)"].reset_index()
    lumped = df[df.model == "lumped (matched)"].reset_index()
    assert (lumped.Fx_N - lugre.Fx_N).abs().max() < 1e-6 * lugre.Fx_N.abs().max()
    assert (out / "tyre_curves.png").stat().st_size > 10_000

    out = tmp_path / "compare"
    assert main(["compare-tyres", "--out", str(out), "--cells", "40", "--wavelengths", "4"]) == 0
    table = pd.read_csv(out / "error_table.csv")
    assert set(table.model) == {"lumped (matched)", "lumped (affine)", "lumped (paper)",
                                "Magic Formula + relaxation"}
    step = table[(table.case == "step +sigma_y") & (table.model == "lumped (matched)")]
    assert float(step.err_Fy.iloc[0]) < 0.03
    assert "| step +sigma_x |" in (out / "error_table.md").read_text()
    fr = json.loads((out / "frequency_response.json").read_text())
    gains = fr["models"]["distributed"]["gain_N"]
    assert gains[0] < gains[-1]  # short wavelengths are filtered by the contact patch
    for name in ("battery.png", "frequency_response.png"):
        assert (out / name).stat().st_size > 10_000


def test_bench_lumped_runs(tmp_path):
    out = tmp_path / "bl"
    assert main(["bench-lumped", "--out", str(out), "--repeat", "4"]) == 0
    data = json.loads((out / "bench_lumped.json").read_text())
    assert len(data["rows"]) == 3
    for r in data["rows"]:
        assert r["casadi_vs_numpy_final_state_rel"] < 1e-8  # both simulators agree
