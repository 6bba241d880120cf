"""Reading trajectories (CSV, .npy, .npz, .mat) and writing solutions to .mat."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

import ipsac
from ipsac.core.errors import ParameterError
from ipsac.core.trajectory_io import read_trajectory, save_mat
from ipsac.network import Scenario, solve

SMALL = Scenario(duration=20.0, frame_length=20.0, slot=1.0)


def test_network_csv(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text("# my design\nx,y\n270,200\n 300 , 205.5\n\n330,200\n")
    data = read_trajectory(path)
    assert list(data) == ["q"]
    np.testing.assert_array_equal(data["q"], [[270, 200], [300, 205.5], [330, 200]])


def test_network_csv_with_altitude_and_columns_in_any_order(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text("Y,X,z\n1,2,40\n3,4,40\n")
    np.testing.assert_array_equal(read_trajectory(path)["q"], [[2, 1, 40], [4, 3, 40]])


def test_letter_csv_with_a_shorter_sensing_column(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("t,x,sensing\n0,400,1\n20,400,6\n,,11\n,,16\n")
    data = read_trajectory(path)
    np.testing.assert_array_equal(data["t"], [0, 20])
    np.testing.assert_array_equal(data["x"], [400, 400])
    np.testing.assert_array_equal(data["sensing"], [1, 6, 11, 16])


def test_sensing_alone(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("sensing\n1\n6\n")
    assert list(read_trajectory(path)) == ["sensing"]


def test_npy_npz_and_mat_row_or_column_vectors(tmp_path):
    q = np.arange(8.0).reshape(4, 2)
    np.save(tmp_path / "q.npy", q)
    np.testing.assert_array_equal(read_trajectory(tmp_path / "q.npy")["q"], q)
    np.savez(tmp_path / "l.npz", t=[0.0, 20.0], x=[400.0, 400.0], sensing=[1.0, 6.0])
    assert read_trajectory(tmp_path / "l.npz")["sensing"].shape == (2,)
    scipy.io.savemat(tmp_path / "q.mat", {"q": q})
    np.testing.assert_array_equal(read_trajectory(tmp_path / "q.mat")["q"], q)
    scipy.io.savemat(
        tmp_path / "l.mat",
        {"t": np.array([[0.0, 20.0]]), "x": np.array([[400.0], [400.0]]), "sensing": 1.0},
    )
    data = read_trajectory(tmp_path / "l.mat")
    assert data["t"].shape == (2,) and data["x"].shape == (2,) and data["sensing"].shape == (1,)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("a.csv", "", "empty"),
        ("a.csv", "a,b\n1,2\n", "header 'a,b'"),
        ("a.csv", "x,y,x\n1,2,3\n", "header"),
        ("a.csv", "x,y\n1,abc\n", "row 2, column y: 'abc' is not a number"),
        ("a.csv", "x,y\n1,2,3\n", "data row 2 has 3 cells"),
        ("a.csv", "t,x,sensing\n0,1,\n1,2,5\n", "column sensing has an empty cell in row 2"),
        ("a.csv", "t,x\n0,1\n1,\n", "2 values of t and 1 of x"),
        ("a.txt", "x,y\n", "unknown suffix '.txt'"),
        ("a.npy", "not numpy", "cannot read it as .npy"),
        ("a.mat", "not matlab", "a.mat"),
        ("a.npz", "not a zip", "cannot read it as .npz"),
    ],
)
def test_bad_files_name_the_file_and_the_problem(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ParameterError, match=match) as info:
        read_trajectory(path)
    assert name in str(info.value)


def test_missing_file_and_wrong_variables(tmp_path):
    with pytest.raises(ParameterError, match="does not exist|no such|not found"):
        read_trajectory(tmp_path / "nothing.csv")
    scipy.io.savemat(tmp_path / "w.mat", {"pos": np.zeros((3, 2))})
    with pytest.raises(ParameterError, match="holds pos; expected q"):
        read_trajectory(tmp_path / "w.mat")
    scipy.io.savemat(tmp_path / "s.mat", {"q": "text"})
    with pytest.raises(ParameterError, match="variable q holds"):
        read_trajectory(tmp_path / "s.mat")


def _mat(path) -> dict:
    return {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}


def test_network_solution_to_mat_round_trip(tmp_path):
    sol = solve(SMALL, "straight-flight")
    out = save_mat(sol, tmp_path / "sol.mat")
    assert out == tmp_path / "sol.mat"
    data = _mat(out)
    n, m = SMALL.num_slots, SMALL.antennas
    shapes = {k: v.shape for k, v in data.items()}
    assert shapes == {
        "scheme": (1,),
        "average_rate": (1, 1),
        "q": (n, 2),
        "user": (n, 1),
        "target": (n, 1),
        "W": (n, m),
        "rate": (n, 1),
        "slot": (1, 1),
    }
    np.testing.assert_array_equal(data["q"], sol.q)
    np.testing.assert_array_equal(data["user"].ravel(), sol.user + 1)  # 1-based, 0 for none
    np.testing.assert_array_equal(data["target"].ravel(), sol.target + 1)
    np.testing.assert_array_equal(data["W"], sol.precoder)
    np.testing.assert_array_equal(data["rate"].ravel(), sol.rate)
    assert str(data["scheme"][0]) == "straight-flight"
    # and back: the q it holds is a trajectory for evaluate
    np.testing.assert_array_equal(read_trajectory(out)["q"], sol.q)
    assert [p.name for p in tmp_path.iterdir()] == ["sol.mat"]  # no temporary file left


def test_letter_solution_to_mat_round_trip(tmp_path):
    p = ipsac.SystemParams(duration=20.0)
    sol = ipsac.solve(p, "proposed")
    data = _mat(save_mat(sol, tmp_path / "l.mat"))
    k, frames = sol.times.size, p.frames
    assert {k_: v.shape for k_, v in data.items()} == {
        "scheme": (1,),
        "average_rate": (1, 1),
        "t": (k, 1),
        "x": (k, 1),
        "sensing": (frames, 1),
        "sensing_x": (frames, 1),
        "W": (frames, p.antennas),
        "sensing_rate": (frames, 1),
        "rate": (1, 1),
    }
    np.testing.assert_array_equal(data["t"].ravel(), sol.times)
    np.testing.assert_array_equal(data["sensing"].ravel(), sol.sensing_starts)
    np.testing.assert_array_equal(data["W"], np.array([s.precoder for s in sol.sensing]))
    assert data["rate"][0, 0] == sol.average_rate
    back = read_trajectory(tmp_path / "l.mat")
    ev = ipsac.evaluate(p, back["t"], back["x"], back["sensing"])
    assert ev.ok and ev.rate == pytest.approx(sol.average_rate, rel=1e-12)


def test_save_mat_refuses_other_suffixes_and_directories(tmp_path):
    sol = solve(SMALL, "straight-flight")
    with pytest.raises(ParameterError, match="--mat: .* does not end in one of .mat"):
        save_mat(sol, tmp_path / "sol.txt")
    (tmp_path / "d.mat").mkdir()
    with pytest.raises(ParameterError, match="--mat"):
        save_mat(sol, tmp_path / "d.mat")
