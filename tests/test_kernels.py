"""Biot-Savart kernels against closed forms, and the compiled assembly against them."""

import dataclasses
import hashlib

import numpy as np
import pytest
from conftest import random_wings
from reference_influence import influence_matrices

from wingopt.conventions import MIRROR
from wingopt.solver import LatticeSettings, ReferenceAircraft
from wingopt.solver.kernels import horseshoe_velocity, leg_velocity, segment_velocity
from wingopt.solver.mesh import build_lattice


def test_long_segment_approaches_the_infinite_line_vortex():
    p = np.array([0.3, 0.0, 0.7])
    v = segment_velocity(p, np.array([0.0, -1e6, 0.0]), np.array([0.0, 1e6, 0.0]))
    d = np.hypot(0.3, 0.7)
    assert np.linalg.norm(v) == pytest.approx(1 / (2 * np.pi * d), rel=1e-9)
    # right-hand rule: the velocity points along (filament direction) x (point - filament)
    expected_dir = np.cross([0, 1, 0], p) / np.linalg.norm(np.cross([0, 1, 0], p))
    np.testing.assert_allclose(v / np.linalg.norm(v), expected_dir, atol=1e-12)


def test_semi_infinite_leg_is_half_the_line_at_its_start_plane():
    a = np.array([1.0, 2.0, 3.0])
    p = a + np.array([0.0, 0.4, -0.3])
    v = leg_velocity(p, a)
    assert np.linalg.norm(v) == pytest.approx(0.5 / (2 * np.pi * 0.5), rel=1e-12)
    far = segment_velocity(p, a, a + np.array([1e7, 0, 0]))
    np.testing.assert_allclose(v, far, rtol=1e-6)


def test_point_on_a_filament_line_gets_nothing_from_it():
    a, b = np.zeros(3), np.array([0.0, 1.0, 0.0])
    assert np.all(segment_velocity(np.array([0.0, 2.5, 0.0]), a, b) == 0)
    assert np.all(leg_velocity(np.array([5.0, 0.0, 0.0]), a) == 0)


def test_core_removes_the_singularity_and_vanishes_far_away():
    a, b = np.zeros(3), np.array([0.0, 1.0, 0.0])
    near = np.array([1e-6, 0.5, 0.0])
    assert np.linalg.norm(segment_velocity(near, a, b, core2=0.01)) < 1e-3
    far = np.array([2.0, 0.5, 0.0])
    np.testing.assert_allclose(segment_velocity(far, a, b, 1e-6), segment_velocity(far, a, b), rtol=1e-6)


def test_compiled_assembly_equals_the_reference_kernels():
    w = random_wings(2, seed=13)
    lat = build_lattice(w, LatticeSettings(4, 6), ReferenceAircraft())
    An_s, An_d, W_s, W_d = influence_matrices(lat)
    for b in range(2):
        A, E = lat.nodes[b, lat.ia], lat.nodes[b, lat.ib]
        core = lat.core2[b][lat.surface[:, None], lat.surface[None, :]]

        def pair(p):
            vR = horseshoe_velocity(p[:, None], A[None], E[None], core)
            vL = horseshoe_velocity(p[:, None], (E * MIRROR)[None], (A * MIRROR)[None], core)
            vL[:, lat.n_mirrored:] = 0
            return vR, vL

        n = lat.normal[b][:, None]
        vR, vL = pair(lat.cp[b])
        scale = np.abs(An_s[b]).max()
        np.testing.assert_allclose(An_s[b], np.sum((vR + vL) * n, -1), rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(An_d[b], np.sum((vR - vL) * n, -1), rtol=0, atol=1e-13 * scale)
        vR, vL = pair(lat.mid[b])
        d = np.arange(lat.n_panels)
        vR[d, d] -= segment_velocity(lat.mid[b][:, None], A[None], E[None], core)[d, d]
        scale = np.abs(W_s[b]).max()
        np.testing.assert_allclose(W_s[b].transpose(0, 2, 1), vR + vL, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(W_d[b].transpose(0, 2, 1), vR - vL, rtol=0, atol=1e-12 * scale)



def test_compiled_assembly_keeps_the_bits_of_the_reference_study():
    """The compiled kernels' exact bits, on two small lattices (with and without the
    tails): the paper study in lockfiles/ was generated with these bits, so a kernel
    change that moves any of them needs a new reference run. The lattices' coordinates
    are rounded to multiples of 2^-20 so that the inputs do not depend on the machine's
    trigonometric functions; the kernels themselves use only correctly rounded IEEE
    operations (no fastmath contraction), so the hash holds on any machine."""
    grid = lambda x: np.round(np.asarray(x) * 2.0**20) / 2.0**20  # noqa: E731
    h = hashlib.sha256()
    for aircraft in (ReferenceAircraft(), None):
        lat = build_lattice(random_wings(3, seed=21), LatticeSettings(6, 10), aircraft)
        lat = dataclasses.replace(lat, **{k: grid(getattr(lat, k)) for k in ("cp", "normal", "mid", "nodes", "core2")})
        for m in influence_matrices(lat):
            h.update(np.ascontiguousarray(m).tobytes())
    assert h.hexdigest() == "d6cb6be8cfc05f5eb846e988b263e3117d96d8341083b032013489cf27d3e9d2"
