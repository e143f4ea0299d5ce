"""The table API and `wingopt solve`: outputs, bad input, nothing written on error."""

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
from conftest import random_cases
from typer.testing import CliRunner

from wingopt.cli.main import app
from wingopt.conventions import INPUT_COLUMNS, OUTPUT_COLUMNS
from wingopt.solver import CaseError, LatticeSettings, SolverConfig, solve

SMALL = SolverConfig(lattice=LatticeSettings(4, 8))
runner = CliRunner()


def good_table(n=3, seed=1):
    cols = random_cases(n, seed)
    return pa.table({"id": np.arange(n) + 100, **cols})


def test_solve_returns_inputs_then_every_output_column():
    t = good_table()
    r = solve(t, config=SMALL)
    assert r.column_names == ["id", *INPUT_COLUMNS, *OUTPUT_COLUMNS]
    assert r.num_rows == 3
    for name in OUTPUT_COLUMNS:
        assert np.all(np.isfinite(r.column(name).to_numpy())), name
    as_dict = solve({c: t.column(c).to_numpy() for c in t.column_names}, config=SMALL)
    for name in ("id", *INPUT_COLUMNS, *OUTPUT_COLUMNS):  # same values, whatever the input type
        np.testing.assert_array_equal(as_dict[name], r.column(name).to_numpy(), err_msg=name)
    # each row is its own case: solving one case alone gives that row (to round-off)
    one = solve(t.slice(1, 1), config=SMALL)
    for name in OUTPUT_COLUMNS:
        np.testing.assert_allclose(one.column(name).to_numpy(), r.column(name).to_numpy()[1:2], rtol=1e-12,
                                   atol=1e-14, err_msg=name)
    assert len({r.column("CL")[i].as_py() for i in range(3)}) == 3  # three different wings, three answers


def test_solve_accepts_pandas_and_returns_pandas():
    pd = pytest.importorskip("pandas")
    df = good_table().to_pandas()
    r = solve(df, config=SMALL)
    assert isinstance(r, pd.DataFrame) and list(r.columns) == ["id", *INPUT_COLUMNS, *OUTPUT_COLUMNS]
    expected = solve(good_table(), config=SMALL)
    for name in OUTPUT_COLUMNS:
        np.testing.assert_array_equal(r[name].to_numpy(), expected.column(name).to_numpy(), err_msg=name)


@pytest.mark.parametrize("mutate,message", [
    (lambda c: c.pop("dihedral"), "missing input column(s): dihedral"),
    (lambda c: c["alpha"].__setitem__(1, np.nan), "row 1 (id 101), column 'alpha': not finite"),
    (lambda c: c["V"].__setitem__(2, np.inf), "row 2 (id 102), column 'V': not finite"),
    (lambda c: c["c_r"].__setitem__(0, -0.5), "row 0 (id 100), column 'c_r': must be positive"),
    (lambda c: c["b"].__setitem__(2, 11.0), "row 2 (id 102), column 'b': outside the design box [5, 10]"),
    (lambda c: c["sweep"].__setitem__(0, 75.0), "row 0 (id 100), column 'sweep': |angle| must be below 60 deg"),
])
def test_bad_input_names_row_and_column(mutate, message):
    t = good_table()
    cols = {c: t.column(c).to_numpy().copy() for c in t.column_names}
    mutate(cols)
    with pytest.raises(CaseError) as exc:
        solve(cols, config=SMALL)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("column,value,message", [
    ("c_r", [True, False, True], "column 'c_r': not a number (true/false values)"),
    ("alpha", ["3.0", "1", "2"], "column 'alpha': not a number (text values)"),
    ("V", [45 + 1j, 40, 50], "column 'V': not a number (complex values)"),
    ("b", np.array([[7.0], [7.0], [7.0]]), "column 'b': expected one value per row"),
    ("id", [1, 2], "id column: 2 values, expected 3"),
])
def test_values_that_are_not_real_numbers_are_refused(column, value, message):
    t = good_table()
    cols = {c: t.column(c).to_numpy().copy() for c in t.column_names}
    cols[column] = value
    with pytest.raises(CaseError) as exc:
        solve(cols, config=SMALL)
    assert message in str(exc.value)


def test_object_columns_of_numbers_are_accepted_and_mixed_ones_refused():
    t = good_table()
    cols = {c: t.column(c).to_numpy().copy() for c in t.column_names}
    cols["alpha"] = np.array(list(cols["alpha"]), dtype=object)
    assert np.isfinite(solve(cols, config=SMALL)["CL"]).all()
    cols["alpha"][2] = "x"
    with pytest.raises(CaseError, match=r"row 2 \(id 102\), column 'alpha': not a number \('x'\)"):
        solve(cols, config=SMALL)


def test_duplicate_columns_are_refused(tmp_path):
    src = tmp_path / "dup.csv"
    src.write_text("id,id,c_r\n1,2,0.9\n")
    res = runner.invoke(app, ["solve", "--input", str(src)])
    assert res.exit_code == 2 and "duplicate column name(s): id" in res.output


def test_outside_the_box_is_allowed_on_request_but_physics_is_still_checked():
    cols = random_cases(1, 3)
    cols["b"][:] = 12.0
    assert np.isfinite(solve(cols, config=SMALL, check_bounds=False)["CL"]).all()
    cols["taper"][:] = 0.0
    with pytest.raises(CaseError, match="column 'taper': must be positive"):
        solve(cols, config=SMALL, check_bounds=False)


def test_cli_single_wing_prints_a_table():
    res = runner.invoke(app, ["solve", "--c-r", "0.9", "--b", "7", "--taper", "0.45", "--sweep", "2", "--twist", "2",
                              "--dihedral", "3", "--alpha", "3", "--V", "45", "--n-chord", "4", "--n-span", "8"])
    assert res.exit_code == 0, res.output
    wing = dict(c_r=0.9, alpha=3.0, sweep=2.0, b=7.0, twist=2.0, taper=0.45, dihedral=3.0, V=45.0)
    expected = solve({k: [v] for k, v in wing.items()}, config=SMALL)
    printed = {}
    for line in res.output.splitlines():
        cells = [c.strip() for c in line.strip("│| ").split("│")]
        if len(cells) == 3:
            printed[cells[0]] = cells[2]
    for name in (*INPUT_COLUMNS, *OUTPUT_COLUMNS):  # every value, as printed (6 significant digits)
        assert printed[name] == f"{float(np.asarray(expected[name])[0]):.6g}", name


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_cli_file_round_trip(tmp_path, suffix):
    src = tmp_path / "cases.csv"
    pacsv.write_csv(good_table(4), src)
    dst = tmp_path / f"out{suffix}"
    res = runner.invoke(app, ["solve", "--input", str(src), "--output", str(dst), "--n-chord", "4", "--n-span", "8"])
    assert res.exit_code == 0, res.output
    table = pacsv.read_csv(dst) if suffix == ".csv" else pq.read_table(dst)
    assert table.num_rows == 4
    assert table.column_names == ["id", *INPUT_COLUMNS, *OUTPUT_COLUMNS]
    expected = solve(good_table(4), config=SolverConfig(lattice=LatticeSettings(4, 8)))
    for name in ("id", *INPUT_COLUMNS, *OUTPUT_COLUMNS):  # CSV text round-trips float64 to 1e-12 here
        np.testing.assert_allclose(table.column(name).to_numpy(), expected.column(name).to_numpy(), rtol=1e-12,
                                   err_msg=name)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["cases.csv", dst.name])  # no temp files left


def test_cli_bad_file_writes_nothing(tmp_path):
    t = good_table(3)
    cols = {c: t.column(c).to_numpy().copy() for c in t.column_names}
    cols["twist"][1] = 9.0
    src = tmp_path / "cases.csv"
    pacsv.write_csv(pa.table(cols), src)
    dst = tmp_path / "out.csv"
    res = runner.invoke(app, ["solve", "--input", str(src), "--output", str(dst)])
    assert res.exit_code == 2
    assert "row 1 (id 101), column 'twist': outside the design box [0, 5]" in res.output
    assert not dst.exists()


def test_cli_output_that_cannot_be_written_is_a_one_line_error(tmp_path):
    src = tmp_path / "cases.csv"
    pacsv.write_csv(good_table(2), src)
    (tmp_path / "taken.csv").mkdir()
    for target, message in ((tmp_path / "taken.csv", "is a directory"),
                            (tmp_path / "file.csv" / "below.csv", "cannot be written")):
        if message == "cannot be written":
            (tmp_path / "file.csv").write_text("a file, not a folder")
        res = runner.invoke(app, ["solve", "--input", str(src), "--output", str(target), "--n-chord", "2",
                                  "--n-span", "4"])
        assert res.exit_code == 2, res.output
        assert message in res.output and "Traceback" not in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cases.csv", "file.csv", "taken.csv"]


def test_cli_output_has_a_normal_file_mode(tmp_path):
    import os

    src, dst = tmp_path / "cases.csv", tmp_path / "out.parquet"
    pacsv.write_csv(good_table(1), src)
    assert runner.invoke(app, ["solve", "-i", str(src), "-o", str(dst), "--n-chord", "2", "--n-span", "4"]).exit_code == 0
    umask = os.umask(0)
    os.umask(umask)
    assert dst.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("args,message", [
    (["--input", "nope.csv"], "input file not found"),
    (["--c-r", "0.9"], "missing wing flag(s)"),
    (["--input", "cases.txt"], "unknown format"),
])
def test_cli_usage_errors(tmp_path, args, message):
    (tmp_path / "cases.txt").write_text("x")
    args = [str(tmp_path / a) if a.endswith((".csv", ".txt")) else a for a in args]
    res = runner.invoke(app, ["solve", *args])
    assert res.exit_code == 2
    assert message in res.output
