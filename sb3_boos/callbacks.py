"""SB3 callbacks for training with a ``BOOSReplayBuffer``."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from sb3_boos.buffers import BOOSReplayBuffer


class OfflineRatioCallback(BaseCallback):
    """Log the demo share of the last sampled batch (``train/offline_ratio``, ``train/n_offline``) at every step.

    For SB3 algorithms such as SAC, whose ``train()`` does not know about demonstrations; ``TDMPC_BOOS`` logs these
    itself.
    """

    def _on_training_start(self) -> None:
        if not isinstance(self.model.replay_buffer, BOOSReplayBuffer):
            raise TypeError(
                f"OfflineRatioCallback needs replay_buffer_class=BOOSReplayBuffer, "
                f"got {type(self.model.replay_buffer).__name__}."
            )

    def _on_step(self) -> bool:
        buffer = self.model.replay_buffer
        if buffer.n_sampled:
            self.logger.record("train/offline_ratio", buffer.last_offline_ratio)
            self.logger.record("train/n_offline", buffer.last_n_offline)
        return True
