"""The throughput benchmark's NumPy step does the kernel's work (so the comparison is fair),
and `roller-racer throughput` (or `bench`) prints its table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from roller_racer import RollerRacerVectorEnv
from roller_racer.lab.cli import main
from roller_racer.lab.throughput import NumpyRacer


def test_numpy_benchmark_step_matches_the_kernel():
    n = 64
    venv = RollerRacerVectorEnv(num_envs=n, max_episode_steps=None)
    venv.reset(seed=4)
    ref = NumpyRacer(n)
    ref.load([venv.state_dict(i) for i in range(n)])
    rng = np.random.default_rng(0)
    for k in range(200):
        a = (
            rng.uniform(-1.2, 1.2, (n, 1)).astype(np.float32)
            if k % 2
            else np.sign(rng.normal(size=(n, 1))).astype(np.float32)
        )
        obs, r, *_ = venv.step(a)
        nobs, nr = ref.step(a)
        np.testing.assert_allclose(nr, r, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(nobs, obs, rtol=1e-5, atol=1e-6)
    for i in (0, n - 1):
        s = venv.state_dict(i)
        assert abs(ref.x[i] - s["x"]) < 1e-10 and abs(ref.phi[i] - s["phi"]) < 1e-12


@pytest.mark.parametrize("command", ["throughput", "bench"])
def test_the_throughput_command_prints_the_table(command, tmp_path, capsys):
    out = tmp_path / "throughput.json"
    assert main([command, "--seconds", "0.02", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| 4096 |" in text
    data = json.loads(out.read_text())
    rows = data["native_vector_env"]
    assert [r["batch"] for r in rows] == [1, 64, 1024, 4096]
    assert all(r["kernel_1_thread"] > 0 and r["numpy"] > 0 for r in rows)
    assert "native_vec_env" in text
    sb3 = data["sb3_make_vec_env"]
    assert [r["batch"] for r in sb3] == [16, 256]
    assert all(r["dummy"] > 0 and r["native"] > 0 for r in sb3)
