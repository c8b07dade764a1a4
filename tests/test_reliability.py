"""Reliability: fuzzed API sequences, reproducibility across threads, long-run invariants,
memory, and concurrency."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roller_racer import RollerRacerEnv, RollerRacerVectorEnv, _core

PHI_MAX = 0.8

# --- fuzzing the Python API ------------------------------------------------------------

finite = st.floats(-3.0, 3.0, allow_nan=False, width=32)
bad_value = st.sampled_from([np.nan, np.inf, -np.inf])
action = st.one_of(
    st.builds(lambda a: np.array([a], dtype=np.float32), finite),
    st.builds(lambda a: np.array([a], dtype=np.float64), bad_value),
    st.builds(lambda a: np.array([a, a], dtype=np.float32), finite),
    st.builds(lambda a: np.array([int(a)], dtype=np.int64), finite),
    st.just("left"),
)
op = st.one_of(
    st.tuples(st.just("step"), action),
    st.tuples(st.just("reset"), st.one_of(st.none(), st.integers(-5, 2**64 + 5))),
    st.tuples(st.just("save"), st.none()),
    st.tuples(st.just("restore"), st.sampled_from(["good", "flip", "short", "empty"])),
)


def _check_invariants(env: RollerRacerEnv) -> None:
    s = env.state_dict()
    vals = [s[k] for k in ("p", "phi", "phid", "psi", "x", "y", "axis_x", "axis_y")]
    assert all(np.isfinite(vals)), s
    assert abs(s["phi"]) <= PHI_MAX
    assert abs(s["phid"]) <= 10.0
    assert abs(np.hypot(s["axis_x"], s["axis_y"]) - 1) < 1e-9


def _valid(name: str, arg) -> bool:
    """Whether the API must accept the call (an oracle written from the documented
    contract, not from what the env does): a finite float32 or float64 action of shape
    (1,), a seed in [0, 2**64) or None, a save, the restore of a blob the env wrote."""
    if name == "step":
        return (
            isinstance(arg, np.ndarray)
            and arg.dtype in (np.float32, np.float64)
            and arg.shape == (1,)
            and bool(np.isfinite(arg).all())
        )
    if name == "reset":
        return arg is None or 0 <= arg < 2**64
    return name == "save" or arg == "good"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(op, min_size=1, max_size=60), st.sampled_from(["velocity", "position"]))
def test_random_api_sequences_never_crash_and_keep_the_invariants(ops, mode):
    """A valid call succeeds; an invalid one is a ValueError that leaves the state exactly
    as it was."""
    env = RollerRacerEnv(action_mode=mode)
    env.reset(seed=0)
    saved = env.get_state()
    for name, arg in ops:
        before = env.get_state()
        valid = _valid(name, arg)
        try:
            if name == "step":
                obs, r, term, trunc, info = env.step(arg)
                assert env.observation_space.contains(obs) and np.isfinite(r)
            elif name == "reset":
                env.reset(seed=arg)
            elif name == "save":
                saved = env.get_state()
            else:
                blob = {
                    "good": saved,
                    "flip": saved[:-9] + bytes([saved[-9] ^ 4]) + saved[-8:],
                    "short": saved[:-1],
                    "empty": b"",
                }[arg]
                env.set_state(blob)
        except ValueError as e:
            assert not valid, f"a valid {name}({arg!r}) was refused: {e}"
            assert env.get_state() == before
        else:
            assert valid, f"an invalid {name}({arg!r}) was accepted"
        _check_invariants(env)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.lists(finite, min_size=4, max_size=4), min_size=1, max_size=80))
def test_random_vector_actions_keep_the_invariants(actions):
    venv = RollerRacerVectorEnv(num_envs=4, max_episode_steps=30)
    venv.reset(seed=1)
    for a in actions:
        obs, r, *_ = venv.step(np.array(a, dtype=np.float32)[:, None])
        assert np.all(np.abs(obs[:, 0]) <= np.float32(PHI_MAX)) and np.all(np.isfinite(r))


# --- bad input at the binding level ------------------------------------------------------


def test_the_core_refuses_non_contiguous_buffers_and_the_envs_accept_views():
    core = _core.BatchCore(4, 0, max_episode_steps=None)
    # info: one row per field (x, y, reward_forward, reward_ctrl, numerical_failure, bound,
    # score)
    obs, info = np.zeros((4, 6), np.float32), np.zeros((7, 4))
    core.reset(obs, info)
    out = (obs, np.zeros(4), np.zeros(4, bool), np.zeros(4, bool), info)
    wide = np.zeros((4, 2), np.float32)
    before = core.get_state()
    with pytest.raises(ValueError, match="contiguous"):
        core.step(wide[:, :1], *out)
    with pytest.raises(ValueError, match="contiguous"):
        core.step(np.zeros((4, 1), np.float32), np.zeros((6, 4), np.float32).T, *out[1:])
    # the shape is checked, not only the length (a (3, 8) buffer would pass for (4, 6))
    with pytest.raises(ValueError, match=r"obs must have shape \[4, 6\], got \[3, 6\]"):
        core.step(np.zeros(4, np.float32), np.zeros((3, 6), np.float32), *out[1:])
    # an env-major info buffer has the right length but the wrong layout
    with pytest.raises(ValueError, match=r"info must have shape \(7, 4\)"):
        core.step(np.zeros(4, np.float32), *out[:4], np.zeros((4, 7)))
    with pytest.raises(ValueError, match=r"info must have shape \(7, 4\)"):
        core.reset(obs, np.zeros((4, 7)))
    assert core.get_state() == before
    # the Gymnasium env copies a strided view of valid actions and steps as usual
    a, b = RollerRacerVectorEnv(num_envs=4), RollerRacerVectorEnv(num_envs=4)
    a.reset(seed=3)
    b.reset(seed=3)
    view = np.tile(np.array([[0.5], [-0.2], [1.0], [0.0]], np.float32), (1, 2))[:, ::2]
    assert not view.flags.c_contiguous
    np.testing.assert_array_equal(a.step(view)[0], b.step(np.ascontiguousarray(view))[0])


# --- kernels -------------------------------------------------------------------------------


def _run_kernel(kernel: str) -> bytes:
    """Every output of 150 steps of 13 envs (lanes and a remainder) with the given kernel."""
    n = 13
    core = _core.BatchCore(n, 7, max_episode_steps=60, action_mode="position")
    core.kernel = kernel
    obs, info = np.zeros((n, 6), np.float32), np.zeros((7, n))
    rew, te, tr = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
    core.reset(obs, info)
    rng = np.random.default_rng(3)
    h = hashlib.sha256()
    for _ in range(150):
        core.step(rng.uniform(-1.5, 1.5, n), obs, rew, te, tr, info)
        for a in (obs, rew, te, tr, info):
            h.update(a.tobytes())
    h.update(core.get_state())
    return h.digest()


def test_every_kernel_steps_to_the_same_bits_and_a_bad_kernel_is_refused():
    digests = {k: _run_kernel(k) for k in ("scalar", "portable", "avx2", "auto")}
    assert len(set(digests.values())) == 1, digests
    core = _core.BatchCore(2, 0)
    assert core.resolved_kernel in ("avx2", "portable")
    with pytest.raises(ValueError, match="kernel"):
        core.kernel = "gpu"
    assert core.kernel == "auto"


# --- reproducibility across thread counts -------------------------------------------------

_RUN = """
import hashlib, numpy as np, roller_racer
env = roller_racer.RollerRacerVectorEnv(num_envs=1024, max_episode_steps=150)
obs, _ = env.reset(seed=5)
h = hashlib.sha256()
for k in range(300):
    a = np.sin(0.1 * k + np.arange(1024, dtype=np.float32))[:, None].astype(np.float32)
    obs, r, te, tr, _ = env.step(a)
    h.update(obs.tobytes()); h.update(r.tobytes())
print(h.hexdigest())
"""


def test_bit_identical_for_one_and_two_rayon_threads():
    digests = []
    for threads in ("1", "2"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        out = subprocess.run(
            [sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, check=True
        )
        digests.append(out.stdout.strip())
    assert digests[0] == digests[1]


# --- long runs -------------------------------------------------------------------------------


def test_with_friction_and_zero_action_the_speed_decays_monotonically_to_zero():
    from roller_racer import BangBangFeedback

    venv = RollerRacerVectorEnv(num_envs=1, max_episode_steps=None, reset_noise_scale=0.0)
    obs, _ = venv.reset(seed=0)
    # drive up to speed with the trapezoid gait, then command zero rate
    policy, state = BangBangFeedback(0.7), None
    for _ in range(3000):
        a, state = policy.predict(obs, state)
        obs, *_ = venv.step(a.reshape(1, 1))
    zero = np.zeros((1, 1), np.float32)
    for _ in range(60):  # the drive brakes to rest
        obs, *_ = venv.step(zero)
    assert venv.state_dict(0)["phid"] == 0.0
    v0 = float(obs[0, 2])
    assert v0 > 1.0
    speeds = []
    for _ in range(15000):  # 300 s
        obs, *_ = venv.step(zero)
        speeds.append(float(obs[0, 2]))
    v = np.array(speeds)
    assert np.all(np.diff(v) <= 0) and 0 <= v[-1] < 1e-3 * v0


def _rss_kib() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_stepping_does_not_grow_resident_memory():
    venv = RollerRacerVectorEnv(num_envs=4096, max_episode_steps=1000)
    venv.reset(seed=0)
    a = np.zeros((4096, 1), np.float32)
    for k in range(100):  # warm-up: allocator pools, numpy caches
        a[:] = 1.0 if (k // 25) % 2 == 0 else -1.0
        venv.step(a)
    start = _rss_kib()
    for k in range(1000):  # 4.1 M env steps, through autoresets
        a[:] = 1.0 if (k // 25) % 2 == 0 else -1.0
        venv.step(a)
    assert _rss_kib() - start < 2048, "resident memory grew by more than 2 MiB"


def test_resets_renders_and_set_state_leak_neither_memory_nor_file_descriptors():
    """A benchmark's loop (issue #58, item 5): steps with, every tenth call, a reset with a
    new seed, a render of every env or a get_state/set_state round trip; after a warm-up the
    resident memory grows by less than 2 MiB and no file descriptor is left open."""
    venv = RollerRacerVectorEnv(num_envs=64, max_episode_steps=200, render_mode="rgb_array")
    venv.reset(seed=0)
    a = np.zeros((64, 1), np.float32)

    def run(calls: int, first: int) -> None:
        for k in range(first, first + calls):
            a[:] = 1.0 if (k // 25) % 2 == 0 else -1.0
            venv.step(a)
            if k % 10 == 9:
                what = (k // 10) % 3
                if what == 0:
                    venv.reset(seed=k)
                elif what == 1:
                    assert len(venv.render()) == 64
                else:
                    venv.set_state(venv.get_state())

    run(300, 0)  # warm-up: allocator pools, numpy caches, the renderer's buffers
    start, fds = _rss_kib(), len(os.listdir("/proc/self/fd"))
    run(3000, 300)
    assert _rss_kib() - start < 2048, "resident memory grew by more than 2 MiB"
    assert len(os.listdir("/proc/self/fd")) == fds


def test_the_soak_command_samples_memory_and_descriptors_and_writes_its_figures(tmp_path):
    import json

    from roller_racer.lab import cli

    out = tmp_path / "soak.json"
    assert (
        cli.main(["soak", "--steps", "20000", "--num-envs", "32", "--mix", "--json", str(out)]) == 0
    )
    res = json.loads(out.read_text())
    calls = 20000 // 32
    assert res["mix"] and res["env_steps"] == calls * 32 and res["num_envs"] == 32
    steps = [x["steps"] for x in res["samples"]]
    assert steps == [32 * k for k in range(calls // 100, calls + 1, calls // 100)]
    assert all(x["fds"] >= 3 and x["rss_mib"] > 0 for x in res["samples"])
    # the extrapolations are the last sample plus the fitted slope over what is left
    fit = [x for x in res["samples"] if x["steps"] > 0.1 * calls * 32]
    slope = np.polyfit([x["steps"] for x in fit], [x["fds"] for x in fit], 1)[0]
    assert res["fds"]["end"] == fit[-1]["fds"]
    assert res["fds"]["at_1e8_steps"] == pytest.approx(fit[-1]["fds"] + slope * (1e8 - calls * 32))


# --- concurrency ---------------------------------------------------------------------------


def _digest_run(venv: RollerRacerVectorEnv, steps: int) -> str:
    h = hashlib.sha256()
    obs, _ = venv.reset(seed=11)
    for k in range(steps):
        obs, r, *_ = venv.step(np.full((venv.num_envs, 1), np.sin(0.2 * k), np.float32))
        h.update(obs.tobytes())
    return h.hexdigest()


def test_two_threads_on_two_envs_match_sequential_runs():
    sequential = [_digest_run(RollerRacerVectorEnv(num_envs=512), 200) for _ in range(2)]
    results: list[str | None] = [None, None]
    envs = [RollerRacerVectorEnv(num_envs=512) for _ in range(2)]

    def work(i: int) -> None:
        results[i] = _digest_run(envs[i], 200)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == sequential


def test_one_env_from_two_threads_serialises_and_never_corrupts():
    venv = RollerRacerVectorEnv(num_envs=2048, max_episode_steps=None)
    venv.reset(seed=0)
    ok = [0, 0]

    def hammer(i: int) -> None:
        a = np.full((2048, 1), 0.3 if i == 0 else -0.3, np.float32)
        for _ in range(200):
            venv.step(a)  # the env's lock serialises the two threads: no call is refused
            ok[i] += 1

    threads = [threading.Thread(target=hammer, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # every call advanced every env by exactly one step
    assert venv.state_dict(0)["steps"] == sum(ok) == 400
    for i in (0, 2047):
        s = venv.state_dict(i)
        assert abs(s["phi"]) <= PHI_MAX and np.isfinite(s["p"])


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: _core.alpha_max(2, float("nan")), "T"),
        (lambda: _core.alpha_max(2, -1.0), "T"),
        (lambda: _core.periodic_regime(0.5, 1, 1.0, rtol=-1.0), "rtol"),
        (lambda: _core.periodic_regime(0.5, 1, 1.0, atol=float("inf")), "atol"),
        (lambda: _core.BatchCore(1, 0).render(0, np.zeros((0, 2)), 0.0, 0.0, 1.0, 0, 10), "width"),
        (
            lambda: _core.BatchCore(1, 0).render(0, np.zeros((0, 2)), 0.0, 0.0, 1.0, 10, 5000),
            "height",
        ),
    ],
)
def test_the_core_refuses_bad_arguments_naming_them(call, name):
    with pytest.raises(ValueError, match=rf"invalid {name} = "):
        call()
