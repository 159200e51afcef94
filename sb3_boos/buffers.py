"""``BOOSReplayBuffer``: SB3's replay buffer with demonstrations mixed into every batch by a schedule (eq. 1-2).

Storage: each observation stream (the Box observation, or each key of a Dict) is kept as a timeline of frames per
env. An episode writes its first observation's ``k`` stacked frames once, then only the newest frame of each next
observation, so a stacked observation costs about one frame instead of SB3's ``2k``. Stacks, next observations and
sequence windows are gathered back from the timeline with one fancy index. Frames live in a ring a little longer than
the transition ring; a transition whose oldest frame has been overwritten is never sampled.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_boos.demos.container import Demonstrations
from sb3_boos.schedules import ExponentialDecay, NoDemos, OfflineSchedule, split_batch

TensorObs = th.Tensor | dict[str, th.Tensor]


class SequenceSamples(NamedTuple):
    """A batch of windows, time-major: ``H + 1`` observations with the ``H`` actions and rewards between them."""

    observations: TensorObs  # (H + 1, B, *obs_shape), or a dict of such tensors
    actions: th.Tensor  # (H, B, action_dim)
    rewards: th.Tensor  # (H, B)
    terminals: th.Tensor  # (H, B), 1.0 where the episode terminated (time-outs are 0: they still bootstrap)


class _FrameStream:
    """One observation stream as a ring of frames per env; ``k`` frames (along axis 0) make one observation."""

    def __init__(
        self, capacity: int, n_envs: int, obs_shape: tuple[int, ...], dtype: np.dtype, k: int, is_image: bool
    ) -> None:
        self.is_image = is_image
        if obs_shape[0] % k:
            raise ValueError(f"frame_stack={k} does not divide the {obs_shape[0]} channels of observations {obs_shape}.")
        self.k = k
        self.frame_shape = (obs_shape[0] // k, *obs_shape[1:])
        self.frames = np.zeros((capacity, n_envs, *self.frame_shape), dtype=dtype)

    def write(self, newest: int, env: int, observation: np.ndarray, n_frames: int) -> None:
        """Write the newest ``n_frames`` frames of one observation at the slots ending at absolute index ``newest``."""
        frames = observation.reshape(self.k, *self.frame_shape)[self.k - n_frames :]
        self.frames[(newest - np.arange(n_frames)[::-1]) % len(self.frames), env] = frames

    def frames_for(self, newest: np.ndarray, env: np.ndarray, n_obs: int) -> np.ndarray:
        """The ``n_obs + k - 1`` frames behind ``n_obs`` consecutive observations: ``(B, n_obs + k - 1, *frame_shape)``."""
        slots = (newest[:, None] + np.arange(1 - self.k, n_obs)) % len(self.frames)
        return self.frames[slots, env[:, None]]

    def matches(self, newest: int, env: int, observation: np.ndarray) -> bool:
        """Whether ``observation`` equals the stack stored with its newest frame at absolute index ``newest``."""
        frames = self.frames_for(np.array([newest]), np.array([env]), 1)[0]
        return bool(np.array_equal(frames.reshape(observation.shape), observation))


def stack_windows(frames: th.Tensor, k: int) -> th.Tensor:
    """Frames ``(B, n + k - 1, C, ...)`` into time-major stacked observations ``(n, B, k * C, ...)``, without copying.

    Observation ``t`` is frames ``t .. t + k - 1`` concatenated along channels (oldest first); consecutive
    observations share ``k - 1`` frames, so the result is a strided view of the input.
    """
    if k == 1:
        return frames.transpose(0, 1)
    frames = frames.contiguous()
    batch, n_frames, channels, *rest = frames.shape
    shape = (batch, n_frames - k + 1, k * channels, *rest)
    view = frames.as_strided(shape, (frames.stride(0), frames.stride(1), *frames.stride()[2:]))
    return view.transpose(0, 1)


class _Store:
    """Transitions of one source (the online ring, or the demonstrations) with frame-timeline observations."""

    def __init__(
        self,
        capacity: int,
        n_envs: int,
        subspaces: dict[str | None, spaces.Space],
        frame_stack: int,
        frame_overhead: float,
        action_dim: int,
        action_dtype: np.dtype,
    ) -> None:
        self.capacity, self.n_envs = capacity, n_envs
        self.n_frame_slots = int(np.ceil(capacity * (1.0 + frame_overhead))) + frame_stack + 1
        self.streams = {}
        for key, space in subspaces.items():
            is_image = is_image_space(space, check_channels=False)
            k = frame_stack if is_image else 1
            self.streams[key] = _FrameStream(self.n_frame_slots, n_envs, space.shape, space.dtype, k, is_image)
        self.k_max = max(stream.k for stream in self.streams.values())
        self.actions = np.zeros((capacity, n_envs, action_dim), dtype=action_dtype)
        self.rewards = np.zeros((capacity, n_envs), dtype=np.float32)
        self.terminals = np.zeros((capacity, n_envs), dtype=np.float32)  # done and not a time-out
        self.obs_frame = np.zeros((capacity, n_envs), dtype=np.int64)  # absolute index of the obs's newest frame
        self.episode_ids = np.full((capacity, n_envs), -1, dtype=np.int64)
        self.frames_written = np.zeros(n_envs, dtype=np.int64)
        self.episode_counter = np.zeros(n_envs, dtype=np.int64)
        self.episode_open = np.zeros(n_envs, dtype=bool)
        self.pos, self.full = 0, False
        self._writes = 0  # bumps on every change, so that valid_starts is computed once per change and horizon
        self._valid_cache: tuple[int, int, np.ndarray] | None = None

    def add(self, obs: list[dict], next_obs: list[dict], action, reward, done, terminal) -> None:
        """Store one transition per env; ``obs[e]`` and ``next_obs[e]`` map stream keys to arrays."""
        self._writes += 1
        for env in range(self.n_envs):
            head = self.frames_written[env] - 1
            continues = self.episode_open[env] and all(
                stream.matches(head, env, obs[env][key]) for key, stream in self.streams.items()
            )
            if not continues:  # an episode starts: store its first observation's whole stack once
                self.episode_counter[env] += 1
                head += self.k_max
                for key, stream in self.streams.items():
                    stream.write(head, env, obs[env][key], stream.k)
            for key, stream in self.streams.items():
                stream.write(head + 1, env, next_obs[env][key], 1)
            self.frames_written[env] = head + 2
            self.obs_frame[self.pos, env] = head
            self.episode_ids[self.pos, env] = self.episode_counter[env]
            self.episode_open[env] = not done[env]
        self.actions[self.pos] = action
        self.rewards[self.pos] = reward
        self.terminals[self.pos] = terminal
        self.pos += 1
        if self.pos == self.capacity:
            self.full, self.pos = True, 0

    def clear(self) -> None:
        self._writes += 1
        self.pos, self.full = 0, False
        self.frames_written[:] = 0
        self.episode_open[:] = False
        self.episode_ids[:] = -1

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    def valid_starts(self, horizon: int) -> np.ndarray:
        """Boolean ``(capacity, n_envs)``: where a window of ``horizon`` consecutive transitions may start (read-only)."""
        if self._valid_cache is not None and self._valid_cache[:2] == (self._writes, horizon):
            return self._valid_cache[2]
        valid = self._compute_valid_starts(horizon)
        valid.flags.writeable = False
        self._valid_cache = (self._writes, horizon, valid)
        return valid

    def _compute_valid_starts(self, horizon: int) -> np.ndarray:
        valid = np.zeros((self.capacity, self.n_envs), dtype=bool)
        n_windows = self.capacity - horizon + 1  # no window wraps around the end of the ring
        if n_windows <= 0:
            return valid
        first = np.arange(n_windows)
        last = first + horizon - 1
        if self.full:  # the newest transition (pos - 1) and the oldest (pos) are not consecutive in time
            written = ~((first <= self.pos - 1) & (last >= self.pos))
        else:
            written = last < self.pos
        same_episode = self.episode_ids[first] == self.episode_ids[last]
        frames_kept = self.obs_frame[first] - (self.k_max - 1) >= (self.frames_written - self.n_frame_slots)[None, :]
        valid[:n_windows] = written[:, None] & same_episode & frames_kept & (self.episode_ids[first] >= 0)
        return valid

    def draw(self, n: int, horizon: int, source: str) -> tuple[np.ndarray, np.ndarray]:
        """``n`` uniformly drawn window starts (row and env indices)."""
        if n == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        rows, envs = np.nonzero(self.valid_starts(horizon))
        if len(rows) == 0:
            raise ValueError(
                f"No {source} window of {horizon} transition(s) to sample yet ({self.size()} stored): "
                "collect more steps first (learning_starts), or use longer episodes."
            )
        pick = np.random.randint(0, len(rows), size=n)
        return rows[pick], envs[pick]

    def window(self, rows: np.ndarray, envs: np.ndarray, horizon: int) -> dict[str, Any]:
        """Frames, actions, rewards and terminals of windows starting at ``(rows, envs)``, batch-major."""
        steps = rows[:, None] + np.arange(horizon)
        newest = self.obs_frame[rows, envs]
        return {
            "frames": {key: s.frames_for(newest, envs, horizon + 1) for key, s in self.streams.items()},
            "actions": self.actions[steps, envs[:, None]],
            "rewards": self.rewards[steps, envs[:, None]],
            "terminals": self.terminals[steps, envs[:, None]],
        }


class BOOSReplayBuffer(ReplayBuffer):
    """Replay buffer whose batches take ``floor(p(t) * B)`` transitions from demonstrations and the rest online.

    A drop-in ``replay_buffer_class`` for SB3's SAC, TD3, DDPG and sb3-contrib's TQC and CrossQ; TD-MPC samples it
    through :meth:`sample_sequences`. ``t`` is the number of batches sampled so far (:attr:`n_sampled`); the first
    ``B_off`` rows of a batch are the demonstrations. Without demos it samples like SB3's buffer.

    :param buffer_size: maximum number of online transitions (over all envs)
    :param observation_space: observation space (Box, or Dict laid out as SB3's ``DictReplayBuffer``)
    :param action_space: action space
    :param device: torch device of the sampled tensors
    :param n_envs: number of parallel envs
    :param optimize_memory_usage: accepted for SB3 compatibility; storage is always compact
    :param handle_timeout_termination: treat time-outs (``info["TimeLimit.truncated"]``) as non-terminal
    :param demos: a :class:`~sb3_boos.demos.Demonstrations` or the path of one saved with ``Demonstrations.save``
    :param schedule: offline ratio p(t); default :class:`~sb3_boos.schedules.ExponentialDecay` with demos,
        :class:`~sb3_boos.schedules.NoDemos` without
    :param frame_stack: frames stacked along the first axis of image observations (3 for ``(9, 84, 84)``);
        1 stores each observation whole
    :param frame_overhead: spare frame slots, as a fraction of ``buffer_size``, for the ``frame_stack`` frames an
        episode stores beyond one per transition; episodes shorter than ``frame_stack / frame_overhead`` steps on
        average make the oldest transitions unavailable a little before they are overwritten
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        demos: Demonstrations | str | Path | None = None,
        schedule: OfflineSchedule | None = None,
        frame_stack: int = 1,
        frame_overhead: float = 0.08,
    ) -> None:
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.optimize_memory_usage = optimize_memory_usage
        self.handle_timeout_termination = handle_timeout_termination
        if not isinstance(frame_stack, int) or isinstance(frame_stack, bool) or frame_stack < 1:
            raise ValueError(f"frame_stack must be an integer >= 1, got {frame_stack!r}.")
        if not 0.0 <= frame_overhead <= 1.0:
            raise ValueError(f"frame_overhead must be in [0, 1], got {frame_overhead!r}.")
        self.frame_stack = frame_stack
        self.is_dict = isinstance(observation_space, spaces.Dict)
        self._subspaces = dict(observation_space.spaces) if self.is_dict else {None: observation_space}
        action_dtype = self._maybe_cast_dtype(action_space.dtype)
        self._online = _Store(
            self.buffer_size, n_envs, self._subspaces, frame_stack, frame_overhead, self.action_dim, action_dtype
        )

        if isinstance(demos, (str, Path)):
            demos = Demonstrations.load(demos)
        if demos is not None and not isinstance(demos, Demonstrations):
            raise TypeError(f"demos must be a Demonstrations, a path to a saved one, or None; got {type(demos).__name__}.")
        if demos is not None:
            demos.check_spaces(observation_space, action_space, where="the replay buffer")
        self.demos = demos
        self._demo_store = self._store_demos(demos, action_dtype) if demos is not None else None
        self.schedule = schedule if schedule is not None else (ExponentialDecay() if demos is not None else NoDemos())
        if not callable(self.schedule):
            raise TypeError(f"schedule must be a callable t -> p such as ExponentialDecay(), got {schedule!r}.")
        self.n_sampled = 0
        self.last_offline_ratio = 0.0
        self.last_n_offline = 0

    def _store_demos(self, demos: Demonstrations, action_dtype: np.dtype) -> _Store:
        # Every demo frame is kept: the frame ring is sized so that nothing is overwritten.
        n_frames = demos.n_transitions + len(demos) * (self.frame_stack + 1)
        store = _Store(demos.n_transitions, 1, self._subspaces, self.frame_stack, 0.0, self.action_dim, action_dtype)
        store.n_frame_slots = n_frames
        for stream in store.streams.values():
            stream.frames = np.zeros((n_frames, 1, *stream.frame_shape), dtype=stream.frames.dtype)
        for episode in demos:
            steps = len(episode.actions)
            for t in range(steps):
                last = t == steps - 1
                store.add(
                    [self._keyed(episode.observations, t)],
                    [self._keyed(episode.observations, t + 1)],
                    episode.actions[t],
                    episode.rewards[t],
                    [last],
                    float(last and episode.terminated),
                )
        return store

    def _keyed(self, obs: np.ndarray | dict[str, np.ndarray], row: int) -> dict[str | None, np.ndarray]:
        """Row ``row`` of an observation batch, keyed by stream."""
        if self.is_dict:
            return {key: np.asarray(obs[key][row]) for key in self._subspaces}
        return {None: np.asarray(obs[row])}

    # SB3 reads and writes these on the buffer itself; BaseBuffer.__init__ sets them before the store exists.
    @property
    def pos(self) -> int:
        return self._online.pos if "_online" in self.__dict__ else 0

    @pos.setter
    def pos(self, value: int) -> None:
        if "_online" in self.__dict__:
            self._online.pos = value
            self._online._writes += 1

    @property
    def full(self) -> bool:
        return self._online.full if "_online" in self.__dict__ else False

    @full.setter
    def full(self, value: bool) -> None:
        if "_online" in self.__dict__:
            self._online.full = value
            self._online._writes += 1

    # --- Writing -------------------------------------------------------------------------------------------------

    def add(
        self,
        obs: np.ndarray | dict[str, np.ndarray],
        next_obs: np.ndarray | dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one transition per env (arrays with a leading ``n_envs`` axis), as SB3's ``ReplayBuffer.add``."""
        done = np.asarray(done, dtype=np.float32).reshape(self.n_envs)
        if self.handle_timeout_termination:
            timeouts = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=np.float32)
        else:
            timeouts = np.zeros(self.n_envs, dtype=np.float32)
        self._online.add(
            [self._keyed(obs, e) for e in range(self.n_envs)],
            [self._keyed(next_obs, e) for e in range(self.n_envs)],
            np.asarray(action).reshape(self.n_envs, self.action_dim),
            np.asarray(reward).reshape(self.n_envs),
            done,
            done * (1.0 - timeouts),
        )

    def reset(self) -> None:
        """Forget all online transitions (the demos and ``n_sampled`` stay)."""
        self._online.clear()

    def size(self) -> int:
        """Number of online transitions stored per env."""
        return self._online.size()

    # --- Sampling ------------------------------------------------------------------------------------------------

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples | DictReplayBufferSamples:
        """A batch of transitions whose first ``floor(p(t) * batch_size)`` rows come from the demonstrations."""
        obs, actions, rewards, terminals = self._mixed_windows(batch_size, horizon=1)
        current, following = _at(obs, 0), _at(obs, 1)
        rewards = rewards[:, 0:1]
        if env is not None:  # VecNormalize works on numpy arrays
            current = self._to_tensor(self._normalize_obs(_to_numpy(current), env))
            following = self._to_tensor(self._normalize_obs(_to_numpy(following), env))
            rewards = self.to_torch(self._normalize_reward(rewards.cpu().numpy(), env))
        samples_class = DictReplayBufferSamples if self.is_dict else ReplayBufferSamples
        return samples_class(current, actions[:, 0], following, terminals[:, 0:1], rewards)

    def sample_sequences(
        self, batch_size: int, horizon: int, image_transform: Callable[[th.Tensor], th.Tensor] | None = None
    ) -> SequenceSamples:
        """``batch_size`` windows of ``horizon + 1`` consecutive observations, mixed by the same schedule.

        A window lies inside one episode (its last step may end it) and never crosses the write head or the end of
        the ring. The first ``floor(p(t) * batch_size)`` columns come from the demonstrations.

        :param batch_size: windows per batch
        :param horizon: transitions per window
        :param image_transform: applied to the frames of each window of image streams before they are stacked,
            ``(B, horizon + frame_stack, C, H, W) -> same`` (e.g. a random shift shared by a window's time steps)
        """
        if not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}.")
        obs, actions, rewards, terminals = self._mixed_windows(batch_size, horizon, image_transform)
        return SequenceSamples(obs, actions.transpose(0, 1), rewards.transpose(0, 1), terminals.transpose(0, 1))

    def _mixed_windows(
        self, batch_size: int, horizon: int, image_transform: Callable[[th.Tensor], th.Tensor] | None = None
    ) -> tuple[TensorObs, th.Tensor, th.Tensor, th.Tensor]:
        """Demo then online windows: time-major observations; batch-major actions, rewards and terminals."""
        n_offline, n_online = self._next_split(batch_size)
        parts = [self._online.window(*self._online.draw(n_online, horizon, "online"), horizon)]
        if n_offline:
            demo_starts = self._demo_store.draw(n_offline, horizon, "demonstration")
            parts.insert(0, self._demo_store.window(*demo_starts, horizon))
        obs = {}
        for key, stream in self._online.streams.items():
            frames = self.to_torch(np.concatenate([p["frames"][key] for p in parts]))
            if image_transform is not None and stream.is_image:
                frames = image_transform(frames)
            obs[key] = stack_windows(frames, stream.k)
        rest = (self.to_torch(np.concatenate([p[name] for p in parts])) for name in ("actions", "rewards", "terminals"))
        return (obs if self.is_dict else obs[None]), *rest

    def sample_demonstrations(
        self, batch_size: int, image_transform: Callable[[th.Tensor], th.Tensor] | None = None
    ) -> tuple[TensorObs, th.Tensor]:
        """``batch_size`` (observation, action) pairs from the demos only, for behaviour cloning; the schedule's
        ``t`` does not advance."""
        if self._demo_store is None:
            raise ValueError("This buffer has no demonstrations to sample.")
        window = self._demo_store.window(*self._demo_store.draw(batch_size, 1, "demonstration"), 1)
        obs = {}
        for key, stream in self._demo_store.streams.items():
            frames = self.to_torch(window["frames"][key][:, : stream.k])  # the current observation's frames only
            if image_transform is not None and stream.is_image:
                frames = image_transform(frames)
            obs[key] = stack_windows(frames, stream.k)[0]
        return (obs if self.is_dict else obs[None]), self.to_torch(window["actions"][:, 0])

    def _next_split(self, batch_size: int) -> tuple[int, int]:
        p = float(self.schedule(self.n_sampled)) if self.demos is not None else 0.0
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"The schedule returned p={p} at t={self.n_sampled}; it must be in [0, 1].")
        n_offline, n_online = split_batch(p, batch_size)
        self.n_sampled += 1
        self.last_offline_ratio, self.last_n_offline = p, n_offline
        return n_offline, n_online

    def valid_starts(self, horizon: int = 1) -> np.ndarray:
        """Boolean ``(buffer_size, n_envs)``: where an online window of ``horizon`` transitions may start."""
        return self._online.valid_starts(horizon)

    def can_sample(self, horizon: int = 1) -> bool:
        """Whether an online window of ``horizon`` transitions exists (a fresh or just-loaded buffer has none)."""
        return bool(self._online.valid_starts(horizon).any())

    def to_torch(self, array: np.ndarray, copy: bool = False) -> th.Tensor:
        """The array as a tensor on the buffer's device (shares memory on the CPU: sampled arrays are fresh)."""
        return th.as_tensor(array, device=self.device)

    def _to_tensor(self, obs: np.ndarray | dict[str, np.ndarray]) -> TensorObs:
        return {k: self.to_torch(v) for k, v in obs.items()} if isinstance(obs, dict) else self.to_torch(obs)

    @property
    def nbytes(self) -> int:
        """Bytes held by the online storage (frames and per-transition arrays; demos excluded)."""
        store = self._online
        arrays = [s.frames for s in store.streams.values()]
        arrays += [store.actions, store.rewards, store.terminals, store.obs_frame, store.episode_ids]
        return sum(a.nbytes for a in arrays)


def _at(obs: TensorObs, t: int) -> TensorObs:
    return {k: v[t] for k, v in obs.items()} if isinstance(obs, dict) else obs[t]


def _to_numpy(obs: TensorObs) -> np.ndarray | dict[str, np.ndarray]:
    return {k: v.cpu().numpy() for k, v in obs.items()} if isinstance(obs, dict) else obs.cpu().numpy()
