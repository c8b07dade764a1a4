"""Type stubs of the native module roller_racer._core (the Rust kernel's bindings)."""

from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "GOAL_INFO_FIELDS",
    "INFO_FIELDS",
    "LIMIT_NAMES",
    "OBS_FIELDS",
    "PARAM_NAMES",
    "BatchCore",
    "__version__",
    "_panic",
    "alpha_max",
    "beta",
    "default_env_config",
    "default_limits",
    "default_params",
    "env_keywords",
    "kx_curve",
    "optimal_stroke",
    "optimal_waisted_stroke",
    "optimize_family",
    "periodic_regime",
    "periodic_regime_samples",
    "stroke_gait",
    "v1_dot",
    "validate",
]

__version__: str
INFO_FIELDS: tuple[str, ...]
GOAL_INFO_FIELDS: tuple[str, ...]
OBS_FIELDS: tuple[str, ...]
LIMIT_NAMES: tuple[str, ...]
PARAM_NAMES: tuple[str, ...]

def default_params() -> dict[str, float]: ...
def default_env_config() -> dict[str, Any]: ...
def default_limits() -> dict[str, float]: ...
def env_keywords() -> list[tuple[str, str, Any, bool, bool]]: ...
def validate(params: dict[str, float], limits: dict[str, float] | None = None) -> None: ...
def v1_dot(
    phi: float,
    phid: float,
    phidd: float,
    v1: float,
    params: dict[str, float] | None = None,
    dynamics: str = "derived",
) -> float: ...
def beta(
    phi: float, params: dict[str, float] | None = None, dynamics: str = "derived"
) -> float: ...
def periodic_regime(
    alpha: float,
    n: int,
    period: float = 1.0,
    phi0: float = 0.0,
    params: dict[str, float] | None = None,
    dynamics: str = "derived",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> dict[str, float]: ...
def periodic_regime_samples(
    t: list[float],
    phi: list[float],
    phid: list[float],
    period: float,
    params: dict[str, float] | None = None,
    dynamics: str = "derived",
) -> dict[str, float]: ...
def kx_curve(
    alphas: npt.NDArray[np.float64],
    n: int,
    period: float = 1.0,
    params: dict[str, float] | None = None,
    dynamics: str = "derived",
) -> npt.NDArray[np.float64]: ...
def _panic(message: str) -> None: ...
def alpha_max(
    n: int, period: float, limits: dict[str, float] | None = None
) -> tuple[float, str]: ...
def optimize_family(
    params: dict[str, float] | None = None,
    limits: dict[str, float] | None = None,
    period: float | None = None,
    n_max: int | None = None,
    dynamics: str = "derived",
) -> dict[str, Any]: ...
def optimal_stroke(
    params: dict[str, float] | None = None,
    limits: dict[str, float] | None = None,
    ctrl_cost_weight: float = 0.0,
    dynamics: str = "derived",
) -> dict[str, Any]: ...
def optimal_waisted_stroke(
    params: dict[str, float] | None = None,
    limits: dict[str, float] | None = None,
    dynamics: str = "derived",
) -> dict[str, Any]: ...
def stroke_gait(
    amplitude: float, rate: float, accel: float, intervals: int
) -> tuple[list[float], list[float], list[float], list[float]]: ...

@final
class BatchCore:
    def __new__(
        cls,
        num_envs: int,
        seed: int,
        *,
        params: dict[str, float] | None = None,
        limits: dict[str, float] | None = None,
        dynamics: str | None = None,
        dt: float | None = None,
        substeps: int | None = None,
        action_mode: str | None = None,
        reward_axis: str | None = None,
        heading_tau: float | None = None,
        ctrl_cost_weight: float | None = None,
        reset_noise_scale: float | None = None,
        phase_clock: float | None = None,
        domain_randomization: dict[str, float] | None = None,
        score_from: float | None = None,
        min_bound: float | None = None,
        score_axis: str | None = None,
        score_bound: str | None = None,
        bound_gait: str | None = None,
        phi_offset: float | None = None,
        phi_offset_spread: float | None = None,
        backlash: float | None = None,
        obs_noise: float | None = None,
        action_delay: int | None = None,
        goal_reward: str | None = None,
        goal_min_distance: float | None = None,
        goal_max_distance: float | None = None,
        goal_radius: float | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: str | None = None,
    ) -> BatchCore: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def info_dim(self) -> int: ...
    @property
    def kernel(self) -> str: ...
    @kernel.setter
    def kernel(self, kernel: str) -> None: ...
    @property
    def resolved_kernel(self) -> str: ...
    @property
    def dt(self) -> float: ...
    def seed(self, seed: int) -> None: ...
    def seed_env(self, index: int, seed: int) -> None: ...
    def reset(
        self,
        obs: npt.NDArray[np.float32],
        info: npt.NDArray[np.float64],
        mask: npt.NDArray[np.bool_] | None = None,
    ) -> None: ...
    def reset_info(self, info: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_]) -> None: ...
    def observe(self, obs: npt.NDArray[np.float32]) -> None: ...
    def step(
        self,
        actions: npt.NDArray[np.float32] | npt.NDArray[np.float64],
        obs: npt.NDArray[np.float32],
        reward: npt.NDArray[np.float64],
        terminated: npt.NDArray[np.bool_],
        truncated: npt.NDArray[np.bool_],
        info: npt.NDArray[np.float64],
        final_obs: npt.NDArray[np.float32] | None = None,
    ) -> None: ...
    def bench(self, steps: int, threads: int | None = None) -> float: ...
    def get_state(self) -> bytes: ...
    def set_state(self, state: bytes) -> None: ...
    def env_state(self, index: int) -> dict[str, float]: ...
    def bounds(self) -> np.ndarray: ...
    def env_params(self, index: int) -> dict[str, float]: ...
    def render(
        self,
        index: int,
        trace: npt.NDArray[np.float64],
        center_x: float,
        center_y: float,
        view_width: float,
        width: int,
        height: int,
    ) -> npt.NDArray[np.uint8]: ...
