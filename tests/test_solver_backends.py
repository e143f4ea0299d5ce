"""The torch solver backend against numpy, the solver's options, and the fast paths
(tail block elimination, induced velocities without matrices) against the plain forms."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from conftest import invoke, random_wings
from reference_influence import influence_matrices

from wingopt.solver import LatticeSettings, ReferenceAircraft, SolverConfig, analyse
from wingopt.solver.backends import NUMPY, TorchBackend, backend_of
from wingopt.solver.devices import resolve_device
from wingopt.solver.halfsystem import HalfSystem
from wingopt.solver.influence import induced_velocity, normal_wash_matrices
from wingopt.solver.mesh import WING, build_lattice
from wingopt.solver.onset import FlightState
from wingopt.solver.vlm import state_coefficients

QUICK = LatticeSettings(n_chord=8, n_span=16)


def assert_outputs_close(a: dict, b: dict, rtol: float):
    """Every output column equal to ``rtol`` of its own scale (max |value| over the batch)."""
    assert a.keys() == b.keys()
    for k in a:
        scale = np.abs(a[k]).max()
        np.testing.assert_allclose(b[k], a[k], rtol=rtol, atol=rtol * scale, err_msg=k)


@pytest.mark.parametrize("lattice, n", [(QUICK, 4), (LatticeSettings(), 1)], ids=["quick-lattice", "paper-lattice"])
def test_torch_backend_on_cpu_gives_numpy_results_to_1e_10(lattice, n):
    wings = random_wings(n, 21)
    ref = analyse(wings, SolverConfig(lattice=lattice)).outputs()
    got = analyse(wings, SolverConfig(lattice=lattice, backend="torch")).outputs()
    assert_outputs_close(ref, got, 1e-10)


def test_torch_backend_wing_alone_and_general_states():
    wings = random_wings(3, 22)
    cfg = dict(lattice=QUICK, aircraft=None)
    assert_outputs_close(analyse(wings, SolverConfig(**cfg)).outputs(),
                         analyse(wings, SolverConfig(**cfg, backend="torch")).outputs(), 1e-10)
    state = FlightState(alpha=np.radians(3.0), V=wings.V, beta=np.radians(2.0), p_hat=0.02, q_hat=0.01, r_hat=-0.015)
    for whole in (False, True):
        ref = state_coefficients(wings, state, SolverConfig(lattice=QUICK), whole_aircraft=whole)
        got = state_coefficients(wings, state, SolverConfig(lattice=QUICK, backend="torch"), whole_aircraft=whole)
        assert_outputs_close(ref, got, 1e-10)


def test_torch_assembly_equals_the_compiled_kernels():
    lat = build_lattice(random_wings(2, 23), QUICK, ReferenceAircraft())
    tb = TorchBackend("cpu")
    An_s, An_d = normal_wash_matrices(lat)
    Ts, Td = (tb.numpy(x) for x in tb.normal_wash(lat))
    for ref, got in ((An_s, Ts), (An_d, Td)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    # random circulations: sums of entries up to ~1e3 times the result's scale
    g = np.random.default_rng(0).normal(size=(2, lat.n_panels, 3))
    for ref, got in zip(induced_velocity(lat, g, g), tb.induced(lat, g, g)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.abs(ref).max())


@pytest.mark.skipif(not torch.cuda.is_available(),
                    reason="no CUDA device: the torch backend was checked on the CPU only")
def test_torch_backend_on_cuda_gives_numpy_results_to_1e_10():
    wings = random_wings(4, 24)
    assert_outputs_close(analyse(wings, SolverConfig()).outputs(),
                         analyse(wings, SolverConfig(backend="torch", device="cuda")).outputs(), 1e-10)


def test_bad_backend_options_are_one_line_errors():
    with pytest.raises(ValueError, match="unknown solver backend 'jax'"):
        SolverConfig(backend="jax")
    with pytest.raises(ValueError, match="unknown solver device 'tpu'"):
        SolverConfig(backend="torch", device="tpu")
    for make in (lambda: SolverConfig(device="cuda"), lambda: backend_of("numpy", "cuda")):
        with pytest.raises(ValueError, match=r"solver.device = 'cuda' needs solver.backend = 'torch'"):
            make()
    assert backend_of() is NUMPY
    if torch.cuda.is_available():
        assert TorchBackend("cuda").device.type == "cuda"
    else:
        with pytest.raises(ValueError, match="torch finds no CUDA device"):
            TorchBackend("cuda")


def test_one_device_rule_for_the_solver_and_the_surrogate(monkeypatch):
    """``resolve_device`` is the rule every setting uses: auto follows the machine, the
    preset check never asks it, and each error names its setting."""
    from wingopt.surrogate.fit import resolve_device as train_device

    for present in (True, False):
        monkeypatch.setattr(torch.cuda, "is_available", lambda: present)
        assert resolve_device("torch", "auto") == ("cuda" if present else "cpu")
        assert train_device("auto") == ("cuda" if present else "cpu")
        assert resolve_device("numpy", "auto") == "cpu" and resolve_device("torch", "cpu") == "cpu"
    assert resolve_device("torch", "cuda", probe=False) == "cuda"  # no CUDA here, but not asked
    with pytest.raises(ValueError, match=r"^train.device = 'cuda' but torch finds no CUDA device"):
        train_device("cuda")
    with pytest.raises(ValueError, match=r"^unknown train backend 'jax'"):
        resolve_device("jax", "cpu", setting="train")


# --- the fast paths against their plain forms --------------------------------------

def test_tail_block_elimination_equals_the_whole_solve():
    lat = build_lattice(random_wings(3, 25), QUICK, ReferenceAircraft())
    mats = normal_wash_matrices(lat)
    sys_ = HalfSystem.of(lat, mats, lat.n_mirrored, lat.n_panels - lat.n_mirrored)
    n_w = int(np.sum(lat.surface == WING))
    rng = np.random.default_rng(1)
    for An, n, nested in ((mats[0], lat.n_mirrored, sys_.nested_sym), (mats[1], lat.n_panels, sys_.nested_anti)):
        rhs = rng.normal(size=(3, n, 4))
        inner, whole = nested(n_w, rhs)
        np.testing.assert_allclose(whole, np.linalg.solve(An[:, :n, :n], rhs), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(inner, np.linalg.solve(An[:, :n_w, :n_w], rhs[:, :n_w]), rtol=1e-12, atol=1e-12)


def test_induced_velocity_is_the_velocity_matrices_applied():
    lat = build_lattice(random_wings(2, 26), QUICK, ReferenceAircraft())
    _, _, W_s, W_d = influence_matrices(lat)
    P = lat.n_panels
    rng = np.random.default_rng(2)
    g_s, g_d = rng.normal(size=(2, P, 5)), rng.normal(size=(2, P, 2))
    v_s, v_d = induced_velocity(lat, g_s, g_d)
    for W, g, v in ((W_s, g_s, v_s), (W_d, g_d, v_d)):
        ref = np.einsum("bics,bsk->bikc", W, g)
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


# --- the pipeline option ------------------------------------------------------------

@pytest.mark.slow  # 20 s; `make test-slow` (the suite keeps to 10 minutes on 2 cores)
def test_generate_with_the_torch_backend_matches_numpy_and_is_hashed(tmp_path, monkeypatch):
    small = ["--preset", "smoke", "--set", "study.n_cases=300", "--set", "execution.executor=inline"]
    calls = []
    real = TorchBackend.normal_wash
    monkeypatch.setattr(TorchBackend, "normal_wash", lambda self, lat: calls.append(len(lat.cp)) or real(self, lat))
    tables = {}
    for backend in ("numpy", "torch"):
        ws = tmp_path / backend
        res = invoke("run", "generate", "--workspace", ws, *small, "--set", f"solver.backend={backend}")
        assert res.exit_code == 0, res.output
        tables[backend] = {k: pq.read_table(ws / f"artifacts/generate/{k}.parquet") for k in ("aero", "dynamics")}
        lock = json.loads((ws / "wingopt.lock").read_text())
        tables[backend]["params"] = lock["stages"]["generate"]["params_hash"]
        assert json.loads((ws / "artifacts/generate/metrics.json").read_text())["solver"]["backend"] == backend
    assert sum(calls) == 300  # every case went through the torch backend (inline: in this process)
    assert tables["numpy"]["params"] != tables["torch"]["params"]
    for k in ("aero", "dynamics"):
        ref, got = tables["numpy"][k], tables["torch"][k]
        assert ref.column_names == got.column_names
        assert_outputs_close({c: ref.column(c).to_numpy() for c in ref.column_names[1:]},
                             {c: got.column(c).to_numpy() for c in ref.column_names[1:]}, 1e-10)


def test_cuda_device_without_torch_backend_is_refused_before_anything_runs(tmp_path):
    ws = tmp_path / "ws"
    res = invoke("run", "generate", "--workspace", ws, "--preset", "smoke", "--set", "solver.device=cuda")
    assert res.exit_code == 2, res.output
    assert "solver.device = 'cuda' needs solver.backend = 'torch'" in res.output
    assert not (ws / "artifacts").exists()


def test_cuda_device_on_a_machine_without_cuda_is_a_one_line_error(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    ws = tmp_path / "ws"
    res = invoke("run", "generate", "--workspace", ws, "--preset", "smoke", "--set", "solver.backend=torch",
                 "--set", "solver.device=cuda")
    assert res.exit_code == 2, res.output
    assert "generate: solver.device = 'cuda' but torch finds no CUDA device" in res.output
    assert "Traceback" not in res.output and not (ws / "artifacts/generate").exists()
