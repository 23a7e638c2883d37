"""The latent GP dynamics model: an encoder, GP dynamics on its latent states, and a decoder
(Section 4.3, Fig. 4.2).

Images o_t (two stacked RGB frames, Section 5.2) are encoded to latent states s_t, the GP
dynamics of ``dynamics.GPDynamics`` predict s_{t+1} from (s_t, a_t), and the decoder maps latent
states back to images. Trained by ``latent_training`` (Sections 4.4, 5.7); planned with like any
model that has ``predict_mean`` (``control``, Section 5.8).

Thesis: Sections 4.3, 4.4, 5.7. Chapters: book/04_3_latent_gp_dynamics.ipynb,
book/05_7_learning_dynamics_from_visual_input.ipynb.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .autoencoders import in_batches
from .data import stack_frames
from .dynamics import GPDynamics
from .nets import IMAGE_SHAPE, as_observations
from .propagation import mean_propagation


class LatentGPDynamics(nn.Module):
    """A latent GP dynamics model from images (Section 4.3, Fig. 4.2).

    encoder: o_t (B, 6, 64, 64) -> s_t (B, S) (a ``nets.Encoder``; its mean when probabilistic);
    gp_dynamics: the identity-mean ``GPDynamics`` on latent transitions (s_t, a_t) -> s_{t+1};
    decoder: s_t -> o_t (a ``nets.Decoder``).

    reward_model: optional, a ``nets.RewardMLP`` on (s_t, a_t) trained with the rest (beyond the
    thesis, ``latent_training.JointConfig.reward``); None for the thesis's model, whose reward is
    fitted afterwards (``control.train_reward_model``).

    ``predict_mean`` makes it a model for ``propagation.mean_propagation`` and the planners, in
    latent space; ``predict_observations`` is Fig. 4.2: encode one observation, propagate the
    latent state through an action sequence, decode every predicted state.
    """

    def __init__(self, encoder: nn.Module, decoder: nn.Module, gp_dynamics: GPDynamics,
                 reward_model: nn.Module | None = None):
        super().__init__()
        if encoder.latent_dim != decoder.latent_dim or encoder.latent_dim != gp_dynamics.state_dim:
            raise ValueError(f"latent sizes differ: encoder {encoder.latent_dim}, decoder "
                             f"{decoder.latent_dim}, GP dynamics {gp_dynamics.state_dim}")
        if reward_model is not None and reward_model.state_dim != encoder.latent_dim:
            raise ValueError(f"the reward model takes states of size {reward_model.state_dim}, the "
                             f"latent states have {encoder.latent_dim}")
        self.encoder, self.decoder, self.gp_dynamics = encoder, decoder, gp_dynamics
        self.reward_model = reward_model      # trained with the rest (JointConfig.reward > 0) or None

    @property
    def latent_dim(self) -> int:
        return self.encoder.latent_dim

    def encode(self, obs, batch_size: int = 256) -> torch.Tensor:
        """Latent states (the encoder's mean) of observations (N, 6, 64, 64): (N, S), no grad."""
        def mean(o):
            out = self.encoder(o)
            return out[0] if isinstance(out, tuple) else out
        self.encoder.eval()
        return in_batches(mean, as_observations(obs, "obs"), batch_size)

    def encode_rollouts(self, rollouts) -> torch.Tensor:
        """Encodings of the observations o_0 .. o_{T-1} of ``rollouts`` (n, T + 1, 6, 64, 64), the
        states at which its actions were taken and its rewards received: (n * T, S), in the order
        of ``rollouts.actions.reshape(-1, A)`` and ``rollouts.rewards.reshape(-1)``."""
        obs = torch.as_tensor(rollouts.observations)[:, :-1]
        return self.encode(obs.reshape(-1, *obs.shape[2:]))

    def decode(self, states, batch_size: int = 256) -> torch.Tensor:
        """Observations (N, 6, 64, 64) in [0, 1] from latent states (N, S), no grad."""
        self.decoder.eval()
        states = torch.as_tensor(states).to(self.decoder.linear.weight.dtype)
        return in_batches(self.decoder, states, batch_size)

    def belief(self, observed_states, frames) -> torch.Tensor:
        """The latent states at T time points from the frames seen, (T + 1, H, W, 3) uint8 (frame
        t and t + 1 make observation o_t, Section 5.2): their encodings (T, S), float64. The
        observed physical states are not used: the agent sees only images."""
        obs = stack_frames(np.asarray(frames)[None].astype(np.float32) / 255.0)[0]  # (T, 6, H, W)
        return self.encode(torch.from_numpy(obs)).to(torch.float64)

    def extend_data(self, states, actions, next_states) -> None:
        """Append latent transitions to the GP's evidence (the networks stay as they are)."""
        self.gp_dynamics.extend_data(states, actions, next_states)

    def refit(self, iterations: int, lr: float = 0.1, progress: bool = False) -> dict:
        """``GPDynamics.refit`` of the latent GP on its evidence."""
        return self.gp_dynamics.refit(iterations, lr=lr, progress=progress)

    def set_evidence(self, obs, actions, next_obs) -> None:
        """Encode transitions (o_t, a_t, o_{t+1}) and make them the GP's evidence (Section 5.9:
        new physics, same networks and hyperparameters)."""
        self.gp_dynamics.set_data(self.encode(obs), actions, self.encode(next_obs))

    def predict_mean(self, states, actions, dtype: torch.dtype | None = None) -> torch.Tensor:
        return self.gp_dynamics.predict_mean(states, actions, dtype=dtype)

    def require_gp(self):
        """The GP of the latent dynamics (for moment matching in latent space)."""
        return self.gp_dynamics.require_gp()

    def predict_observations(self, obs0, actions) -> tuple[torch.Tensor, torch.Tensor]:
        """From observations o_0 (B, 6, 64, 64) and actions (B, H, A): the predicted latent
        states s_1..s_H (B, H, S) and their decoded observations (B, H, 6, 64, 64)."""
        actions = torch.as_tensor(actions)
        latents = mean_propagation(self, self.encode(obs0), actions)
        B, H, S = latents.shape
        return latents, self.decode(latents.reshape(B * H, S)).reshape(B, H, *IMAGE_SHAPE)
