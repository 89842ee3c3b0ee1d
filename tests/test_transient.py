"""Full transient (HHT-alpha / Newmark): textbook responses, the static limit, streaming, errors
(thesis §3.5)."""

import numpy as np
import pyarrow.parquet as pq
import pytest

from coaster_mj.errors import CoasterError
from coaster_mj.fem.factor import Factorization
from coaster_mj.fem.modal import modal_analysis
from coaster_mj.fem.stress import vm_space
from coaster_mj.fem.transient import Damping, full_transient


@pytest.fixture(scope="module")
def beam(box_beam, cantilever):
    bb = box_beam(length=1.2, b=0.1, h=0.1, t=0.02, nx=6, nwall=1, ncore=1, fixed=cantilever())
    return bb.system, modal_analysis(bb.system, 4)


def test_suddenly_applied_load_sdof_overshoots_twice_the_static(spring_chain):
    s = spring_chain([4.0e6], [10.0])                 # f = 100.7 Hz
    T1 = 2 * np.pi / np.sqrt(4.0e5)
    t = np.arange(0, 3 * T1, T1 / 400)
    q = np.full((t.size, 1), 1.0e4)                   # constant from t = 0, the mass at rest
    r = full_transient(s, t, q, initial="rest")
    u_static = 1.0e4 / 4.0e6
    assert r.disp_max.max() / u_static == pytest.approx(2.0, rel=1e-4)
    # the response is u_st (1 - cos wt), up to Newmark's period elongation (w dt)^2/12
    w_num = np.sqrt(4.0e5) / (1 + (np.sqrt(4.0e5) * T1 / 400) ** 2 / 12) ** 0.5
    assert np.allclose(r.disp_max, u_static * np.abs(1 - np.cos(w_num * t)), atol=2e-4 * u_static)


def test_suddenly_applied_load_on_a_beam_mode_overshoots_twice(beam):
    s, m = beam
    f = s.M @ m.shapes[:, 0]                          # excites the first mode only
    s1 = type(s)(K=s.K, M=s.M, loads=f[:, None], load_names=["p"], stress_matrix=s.stress_matrix,
                 disp_matrix=s.disp_matrix, points=s.points)
    T1 = 1 / m.freq_hz[0]
    t = np.arange(0, 2 * T1, T1 / 200)
    r = full_transient(s1, t, np.ones((t.size, 1)), initial="rest")
    u_st = Factorization(s.K).solve(f)
    d_st = np.linalg.norm(s.disp(u_st).reshape(-1, 3), axis=1).max()
    assert r.disp_max.max() / d_st == pytest.approx(2.0, rel=2e-3)
    assert r.sigma_vm_max.max() / r.sigma_vm_max[0 + 1:].min() > 10      # starts from zero


def test_slow_load_gives_the_static_solution_every_step(beam):
    s, m = beam
    T1 = 1 / m.freq_hz[0]
    t = np.arange(0, 100 * T1, T1 / 4)               # load period 100 T1, dt = T1 / 4
    w = 2 * np.pi / (100 * T1)
    q = np.zeros((t.size, 6))
    q[:, 2] = -9.81 * (1 + 0.5 * np.cos(w * t))      # vertical acceleration (starts at rest: cos)
    q[:, 1] = 3.0 * np.cos(w * t)                     # lateral, changing sign
    r = full_transient(s, t, q)
    U = Factorization(s.K).solve(s.loads @ q.T)        # static solution of every step
    vm_st = np.linalg.norm(vm_space(s.stress(U).reshape(-1, 6, t.size)), axis=1).max(axis=0)
    d_st = np.linalg.norm(s.disp(U).reshape(-1, 3, t.size), axis=1).max(axis=0)
    assert np.max(np.abs(r.sigma_vm_max / vm_st - 1)) < 0.005
    assert np.max(np.abs(r.disp_max / d_st - 1)) < 0.005


def test_damped_sdof_free_decay_and_hht_dissipation(spring_chain):
    k, mass = 4.0e6, 10.0
    s = spring_chain([k], [mass])
    w = np.sqrt(k / mass)
    zeta = 0.05
    d = Damping(alpha_m=2 * zeta * w, beta_k=0.0)    # C = 2 zeta w m
    T1 = 2 * np.pi / w
    t = np.arange(0, 10 * T1, T1 / 500)
    q = np.full((t.size, 1), 1.0e4)
    r = full_transient(s, t, q, damping=d, initial="rest")
    u_st = 1.0e4 / k
    wd = w * np.sqrt(1 - zeta ** 2)
    exact = u_st * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    assert np.allclose(r.disp_max, np.abs(exact), atol=2e-3 * u_st)
    # HHT alpha = -0.3 damps a mode sampled coarsely (w dt = 3); Newmark alpha = 0 does not
    t2 = np.arange(0, 200) * 3.0 / w
    q2 = np.full((t2.size, 1), 1.0e4)
    amp = [np.ptp(full_transient(s, t2, q2, alpha=a, initial="rest").disp_max[-40:]) for a in (0.0, -0.3)]
    assert amp[0] > 1.9 * u_st and amp[1] < 1e-3 * u_st


def test_streamed_parquet_holds_every_step(tmp_path, beam):
    s, _ = beam
    t = np.linspace(0, 1.0, 101)
    q = np.zeros((t.size, 6))
    q[:, 2] = -9.81 + np.sin(6 * t)
    r = full_transient(s, t, q, recorder_path=tmp_path / "steps.parquet", meta={"config": 1})
    tab = pq.read_table(tmp_path / "steps.parquet")
    assert tab.num_rows == t.size
    assert np.allclose(tab.column("sigma_vm_max_pa").to_numpy(), r.sigma_vm_max)
    assert tab.schema.metadata[b"hotspot_node"] == str(r.hotspot_node).encode()
    # the hot-spot tensor is the stress of that node, and its von Mises is below the step maximum
    hs_vm = np.linalg.norm(vm_space(r.hotspot_stress.T[None]), axis=1)[0]
    assert np.all(hs_vm <= r.sigma_vm_max * (1 + 1e-12))
    assert hs_vm.max() == pytest.approx(r.sigma_vm_max.max(), rel=0.02)


def test_bad_input(beam):
    s, _ = beam
    q = np.zeros((3, 6))
    with pytest.raises(CoasterError, match=r"time steps must increase \(t\[1\]"):
        full_transient(s, np.array([0.0, 0.2, 0.2]), q)
    with pytest.raises(CoasterError, match="HHT alpha"):
        full_transient(s, np.array([0.0, 0.1, 0.2]), q, alpha=0.5)
    with pytest.raises(CoasterError, match="initial condition"):
        full_transient(s, np.array([0.0, 0.1, 0.2]), q, initial="moving")


@pytest.mark.parametrize("step,alpha,damping", [(20.0, 0.0, None), (2.0, 0.0, None), (2.0, -0.1, Damping(5.0, 2e-6))])
def test_krylov_solver_equals_step_by_step_substitution(beam, step, alpha, damping):
    """The Krylov-space solution of the full step equations = one back-substitution per step."""
    from coaster_mj.fem.krylov import full_transient_krylov
    s, m = beam
    T1 = 1 / m.freq_hz[0]
    t = np.arange(200) * step * T1
    q = np.zeros((t.size, 6))
    q[:, 2] = -9.81 + 2.0 * np.sin(2 * np.pi * t / (60 * T1 * step))
    q[:, 1] = 1.0 * np.cos(2 * np.pi * t / (37 * T1 * step))
    q[:, 4] = 0.5 * np.sin(2 * np.pi * t / (23 * T1 * step))
    a = full_transient(s, t, q, alpha=alpha, damping=damping)
    b = full_transient_krylov(s, t, q, alpha=alpha, damping=damping, hotspot=a.hotspot_node, res_tol=1e-9)
    assert b.info["residual_max"] <= 1e-8
    assert np.max(np.abs(b.sigma_vm_max / a.sigma_vm_max - 1)) < 1e-6
    assert np.max(np.abs(b.disp_max / a.disp_max - 1)) < 1e-6
    assert np.max(np.abs(b.hotspot_stress - a.hotspot_stress)) < 1e-6 * np.abs(a.hotspot_stress).max()


def test_streamed_parquet_units_per_field_and_exact_times(tmp_path, beam):
    """Every column's unit as field metadata and in pandas' df.attrs; t == step * dt_s exactly,
    whatever float error the input times carry; the source path written relative."""
    import pandas as pd

    from coaster_mj.fem.recording import STEP_UNITS

    s, _ = beam
    dt = 0.25
    t = np.cumsum(np.r_[0.0, np.full(40, dt / 3)]) * 3     # 0, 0.25000000000000006, ...
    assert not np.array_equal(t, np.arange(t.size) * dt)
    q = np.zeros((t.size, 6))
    q[:, 2] = -9.81
    (tmp_path / "ride").mkdir()
    meta = {"config": 1, "dt_s": dt, "source": str(tmp_path / "ride" / "timeseries.parquet")}
    (tmp_path / "out").mkdir()
    full_transient(s, t, q, recorder_path=tmp_path / "out" / "steps.parquet", meta=meta)
    path = tmp_path / "out" / "steps.parquet"
    schema = pq.read_schema(path)
    df = pd.read_parquet(path)
    for name in df.columns:
        assert schema.field(name).metadata[b"unit"] == STEP_UNITS[name].encode()
        assert df.attrs["units"][name] == STEP_UNITS[name]
    assert df.attrs["units"]["sigma_vm_max_pa"] == "Pa" and df.attrs["units"]["t"] == "s"
    assert np.array_equal(df["t"].to_numpy(), df["step"].to_numpy() * dt)
    assert df.attrs["source"] == "../ride/timeseries.parquet"
    assert str(tmp_path).encode() not in b"".join(schema.metadata.values())


def test_krylov_solution_recorded_later_is_the_same_result(beam, tmp_path):
    """The solve and the recording split (the pipeline records in another process): the
    solution recorded afterwards gives the same per-step maxima, bit for bit, as one call."""
    from coaster_mj.fem.krylov import KrylovSolution, full_transient_krylov
    s, m = beam
    t = np.arange(120) * 5.0 / m.freq_hz[0]
    q = np.zeros((t.size, 6))
    q[:, 2] = -9.81 + 2.0 * np.sin(2 * np.pi * t / t[-1] * 3)
    q[:, 1] = np.cos(2 * np.pi * t / t[-1] * 5)
    one = full_transient_krylov(s, t, q, hotspot=0, recorder_path=tmp_path / "one.parquet")
    sol = full_transient_krylov(s, t, q, hotspot=0, record=False)
    assert isinstance(sol, KrylovSolution) and sol.hotspot_node == 0
    two = sol.record(tmp_path / "two.parquet")
    for name in ("sigma_vm_max", "vm_node", "disp_max", "disp_node", "hotspot_stress"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name
    assert pq.read_table(tmp_path / "one.parquet").equals(pq.read_table(tmp_path / "two.parquet"))
