"""Training latent GP dynamics models from images (Sections 4.5, 5.7).

- ``train_separate`` (Section 4.5 / 5.7.1): the two-stage model. Take a trained AE or VAE of
  Section 5.5 (fixed), encode rollouts, fit an identity-mean GP on the latent transitions exactly
  as on physical states (Section 5.6: Adam 0.1, the same priors and penalty).
- ``train_joint`` (Section 5.7.2): encoder, decoder and GP hyperparameters together on the MLL
  objective (or the KL objective) over minibatches of transitions, Adam 1e-3 for the networks,
  the logistic schedule of Eq. (5.7.1) for the GP; after every epoch the GP gets its evidence
  (a fixed random subset of ``gp_evidence`` training transitions, encoded with the current
  encoder) and the 1-step image error on the validation sequences is recorded; the epoch with
  the lowest one is kept (model selection on validation data). Checkpoint / resume as for the
  autoencoders.

Image errors here are on the predicted frame i_{t+h} (the first three channels of the decoded
observation) against the noise-free rendered frame, summed over its 64 x 64 x 3 values: the same
measure for physical-state models (true renderer) and latent models (decoder).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from . import envs
from .checkpoint import checkpoint_path, cpu_state, load_checkpoint, save_checkpoint, state_fingerprint
from .data import Rollouts, collect_rollouts, rollouts_fingerprint
from .dynamics import GPDynamics, transitions
from .latent_model import LatentGPDynamics
from .nets import Decoder, Encoder, RewardMLP
from .joint_config import GP_LR, OBJECTIVES, SVGP_SCALES, JointConfig  # noqa: F401  (JointConfig: its settings)
from .objectives import logistic_lr
from .progress import tqdm
from .sparse_gp import SparseGP



def collect_sequences(env_id: str, sequences: int, val: int, test: int, transitions: int, seed: int = 0,
                      progress: bool = True) -> tuple[Rollouts, Rollouts, Rollouts]:
    """Train / validation / test sequences of ``transitions`` steps each (Section 5.7.2: 500 / 50 /
    50 sequences of 30 at the thesis's budget), with the system's action repeat (``action_repeat``
    of its class, ``envs.system``). ``recipes.joint_data`` gives the book's at a budget."""
    r = collect_rollouts(env_id, sequences + val + test, transitions, seed=seed,
                         action_repeat=envs.system(env_id).action_repeat, progress=progress)
    return r.split(sequences, val, test)


def frame_sse(decoded: torch.Tensor, frames_uint8: np.ndarray) -> np.ndarray:
    """Squared error of the current frame (channels 0-2 of decoded observations (..., 6, H, W))
    against noise-free frames (..., H, W, 3) uint8, summed over the frame: (...,)."""
    truth = torch.from_numpy(np.moveaxis(frames_uint8, -1, -3).astype(np.float32) / 255.0)
    sse = (decoded[..., :3, :, :] - truth.to(decoded.device)).square().flatten(-3).sum(-1)
    return sse.cpu().numpy()


def latent_multistep_errors(model: LatentGPDynamics, rollouts: Rollouts, horizon: int) -> dict:
    """Fig. 5.15 / 5.20 for a latent model: from each rollout's first observation and its true
    actions, predict ``horizon`` steps; ``image_sse`` (horizon,) is the mean over rollouts of
    ``frame_sse`` at steps 1..horizon, ``latent_rmse`` (horizon,) the RMSE against the encodings
    of the true observations (not comparable between models: each learns its own latent space)."""
    if not 1 <= horizon <= rollouts.length:
        raise ValueError(f"horizon must be in 1..{rollouts.length}, got {horizon}")
    obs = torch.from_numpy(rollouts.observations)                         # (n, T + 1, 6, H, W)
    latents, decoded = model.predict_observations(obs[:, 0], rollouts.actions[:, :horizon])
    sse = frame_sse(decoded, rollouts.frames[:, 2:horizon + 2])           # frame of o_h is frames[h + 1]
    n, T1 = obs.shape[:2]
    true_latents = model.encode(obs[:, 1:horizon + 1].reshape(-1, *obs.shape[2:])).reshape(n, horizon, -1)
    rmse = (latents - true_latents.double()).square().mean((0, 2)).sqrt().numpy()
    return {"image_sse": sse.mean(0), "latent_rmse": rmse}


def one_step_image_error(model: LatentGPDynamics, obs: torch.Tensor, actions, frames) -> float:
    """Mean ``frame_sse`` of 1-step predictions over all transitions of sequences
    obs (n, T + 1, 6, H, W), actions (n, T, A), frames (n, T + 2, H, W, 3)."""
    n, T = actions.shape[:2]
    s = model.encode(obs[:, :-1].reshape(n * T, *obs.shape[2:]))
    s_next = model.predict_mean(s, torch.as_tensor(actions).reshape(n * T, -1))
    decoded = model.decode(s_next)
    return float(frame_sse(decoded, frames[:, 2:].reshape(n * T, *frames.shape[2:])).mean())


def train_separate(env_id: str, autoencoder, iterations: int, rollouts: int = 15, length: int = 75,
                   seed: int = 0, action_repeat: int = 1,
                   progress: bool = True) -> tuple[LatentGPDynamics, dict, Rollouts]:
    """Section 5.7.1: a GP on the fixed latents of ``autoencoder`` (its encoder's mean).

    Fits on ``rollouts`` x ``length`` random rollouts (15 x 75 in the thesis) for ``iterations``
    Adam steps (lr 0.1, Section 5.6's priors and penalty), recording the 1-step latent RMSE on 5
    further rollouts. ``action_repeat``: of those rollouts, i.e. the GP's time step (the
    autoencoder itself is unchanged; 3 compares with the CartPole joint model on its own terms).

    Returns:

    | Symbol   | Shape | Description                                                          |
    |----------|-------|----------------------------------------------------------------------|
    | model    | -     | the ``LatentGPDynamics``: the autoencoder's networks and the fitted GP |
    | history  | dict  | ``GPDynamics.fit``'s, with ``val_rmse`` (T,) on the 5 further rollouts |
    | rollouts | -     | the training rollouts (``Rollouts``)                                  |
    """
    data = collect_rollouts(env_id, rollouts + 5, length, seed=1000 + seed,
                            action_repeat=action_repeat, progress=progress)
    train, val = data.split(rollouts, 5)
    model = LatentGPDynamics(autoencoder.encoder, autoencoder.decoder,
                             GPDynamics(autoencoder.encoder.latent_dim, train.actions.shape[-1]))

    def latents(r: Rollouts) -> np.ndarray:
        obs = torch.from_numpy(r.observations.reshape(-1, *r.observations.shape[2:]))
        return model.encode(obs).reshape(r.n_rollouts, r.length + 1, -1).numpy()

    history = model.gp_dynamics.fit(*transitions(latents(train), train.actions),
                                    iterations=iterations, lr=0.1,
                                    validation=transitions(latents(val), val.actions), progress=progress)
    return model, history, train


REWARD_HIDDEN = 100                 # the reward MLP's hidden units (Section 5.8), also when trained jointly


def new_latent_model(env_id: str, action_dim: int, width: int, probabilistic: bool,
                     init_from=None, inducing: int = 0, seed: int = 0,
                     reward_hidden: int = 0) -> LatentGPDynamics:
    """An untrained latent model of ``env_id``'s latent size (its GP has no evidence yet);
    ``init_from``: an ``Autoencoder`` whose encoder and decoder weights it starts from (a warm start
    from Section 5.5, beyond the thesis; a Gaussian encoder's log-variance head is not copied into a
    Dirac encoder), or a ``LatentGPDynamics`` (a round of ``training_scheme``), whose reward model
    it also starts from (``train_joint`` gives it that model's GP hyperparameters with the first
    evidence). ``inducing``: M > 0 makes its GP a ``SparseGP`` with M inducing inputs, which start
    at k-means centres (seeded by ``seed``) of its first evidence. ``reward_hidden`` > 0: a reward MLP with that many hidden units trained with it
    (``JointConfig.reward``)."""
    latent_dim = envs.system(env_id).latent_dim
    encoder = Encoder(latent_dim, probabilistic=probabilistic, width=width)
    decoder = Decoder(latent_dim, width=width)
    reward = RewardMLP(latent_dim, action_dim, reward_hidden) if reward_hidden else None
    if init_from is not None:
        enc_state = {k: v for k, v in init_from.encoder.state_dict().items()
                     if k in encoder.state_dict() and v.shape == encoder.state_dict()[k].shape}
        encoder.load_state_dict(enc_state, strict=False)
        decoder.load_state_dict(init_from.decoder.state_dict())
        if reward is not None and getattr(init_from, "reward_model", None) is not None:
            reward.load_state_dict(init_from.reward_model.state_dict())
    factory = SparseGP.factory(inducing, seed=seed) if inducing else None
    return LatentGPDynamics(encoder, decoder, GPDynamics(latent_dim, action_dim, gp_factory=factory), reward)


def checkpoint_settings(env_id: str, train: Rollouts, val: Rollouts, config: JointConfig,
                        init_from=None) -> dict:
    """What a checkpoint of ``train_joint`` must have been written with to be resumed: the
    configuration but its epochs (a longer run continues a shorter one; the schedule's turning
    epoch must agree), the data and the warm start."""
    return {"config": {**config.replace(epochs=1, turn_epoch=None).fields(), "turn": config.turn},
            "env_id": env_id, "data": rollouts_fingerprint(train, val),
            "init_from": None if init_from is None else state_fingerprint(init_from)}


def train_joint(env_id: str, train: Rollouts, val: Rollouts, config: JointConfig, init_from=None,
                checkpoint: str | Path | None = None, device=None,
                progress: bool = True) -> tuple[LatentGPDynamics, dict]:
    """Section 5.7.2. Returns the model (best validation epoch, evidence set) and its history.

    Args:
        train, val: sequences from :func:`collect_sequences` (or ``recipes.joint_data``).
        config: the run's settings (:class:`JointConfig`).
        init_from: an ``Autoencoder`` to start the encoder and decoder from (beyond the thesis),
            or a ``LatentGPDynamics`` to start the whole model from (its networks, its GP's
            hyperparameters and its reward model; a round of ``training_scheme``).
        checkpoint: file written after every epoch; if it exists, training resumes from it. It is
            refused (ValueError) if it was written with other settings, other data or another warm
            start; a run with more ``epochs`` continues a finished one.
        device: where to train (e.g. ``lgp_minimal.get_device()``; None: the CPU): the networks,
            the GP and the sequences move there; the returned model, its evidence and the
            checkpoint are on the CPU. Minibatch order and noise come from a CPU generator.
    Returns:
        the model (best epoch, on the CPU, its GP's evidence set) and its history, a dict
        (T = epochs, E = S latent dimensions, one GP each):

        | Key               | Shape          | Description                                      |
        |-------------------|----------------|--------------------------------------------------|
        | ``loss``          | (T,)           | the objective per training transition            |
        | ``reconstruction``| (T,)           | term I of Eq. (4.4.15) (MLL objective)           |
        | ``mll_per_point`` | (T,)           | term III per batch point (MLL objective)         |
        | ``val_one_step``  | (T,)           | 1-step frame SSE on ``val`` (selects the epoch)  |
        | ``gp_lr``         | (T,)           | the GP's learning rate, Eq. (5.7.1)              |
        | ``lengthscale``   | (T, E, S + A)  | the GP hyperparameters after each epoch          |
        | ``outputscale``   | (T, E)         |                                                  |
        | ``noise``         | (T, E)         |                                                  |
        | ``epoch_time_s``  | (T,)           | seconds per epoch                                |
        | ``best_epoch``    | int            | the epoch (1-based) the model holds              |
    """
    if not isinstance(config, JointConfig):
        raise TypeError(f"config must be a JointConfig (e.g. recipes.joint_config(budget)), got "
                        f"{type(config).__name__}")
    for name, split in (("train", train), ("val", val)):
        if split.actions.shape[0] == 0 or split.actions.shape[1] == 0:
            raise ValueError(f"{name} holds no transitions (shape {tuple(split.actions.shape)}): the joint "
                             "model trains on train and picks its epoch on val; give each at least one "
                             "sequence (recipes.joint_data returns train, val, test)")
    epochs, batch, seed = config.epochs, config.batch_size, config.seed
    turn = config.turn
    torch.manual_seed(seed)
    device = torch.device("cpu" if device is None else device)
    model = new_latent_model(env_id, train.actions.shape[-1], config.width, config.probabilistic,
                             init_from, inducing=config.inducing, seed=seed,
                             reward_hidden=REWARD_HIDDEN if config.reward else 0).to(device)
    obs = torch.from_numpy(train.observations).to(device)                 # (n, T + 1, 6, H, W)
    acts = torch.from_numpy(train.actions.astype(np.float32)).to(device)
    rewards = torch.from_numpy(train.rewards.astype(np.float32)).to(device)   # (n, T), r(s_t, a_t)
    steps_ahead = config.multistep
    if steps_ahead > train.length:
        raise ValueError(f"JointConfig.multistep ({steps_ahead}) must not exceed the sequences' length ({train.length})")
    val_obs = torch.from_numpy(val.observations).to(device)
    n, T = acts.shape[:2]
    N = n * T
    generator = torch.Generator().manual_seed(seed)
    evidence = torch.randperm(N, generator=generator)[:config.evidence]
    ev_i, ev_t = evidence // T, evidence % T

    def set_evidence():
        model.set_evidence(obs[ev_i, ev_t], acts[ev_i, ev_t], obs[ev_i, ev_t + 1])
        if config.inducing:
            # the encoder moves the latents the inducing inputs summarise: Z to k-means centres of
            # the encoded evidence, q(u) to its optimum there, every epoch (never a stale Z or q)
            model.gp_dynamics.gp.place_inducing(seed=seed)
            model.gp_dynamics.gp.set_optimal_variational()

    set_evidence()
    if isinstance(init_from, LatentGPDynamics) and not config.inducing:    # a whole model's warm start
        start = init_from.require_gp()
        model.gp_dynamics.gp.set_hyperparameters(start.lengthscale.detach(), start.outputscale.detach(),
                                                 start.noise.detach())
    nets = list(model.encoder.parameters()) + list(model.decoder.parameters())
    if model.reward_model is not None:
        nets += list(model.reward_model.parameters())
    gp = model.gp_dynamics.gp
    if config.inducing:
        # between renewals q(u) moves with the latents at the networks' rate; the kernel
        # hyperparameters follow Eq. (5.7.1) as the exact GP's do
        nets += [gp.q_mean, gp.q_sqrt]
        hyper = [gp.raw_lengthscale, gp.raw_outputscale, gp.raw_noise]
    else:
        hyper = gp.parameters()
    opt_nets = torch.optim.Adam(nets, lr=config.lr)
    opt_gp = torch.optim.Adam(hyper, lr=config.gp_lr[0])
    keys = ("loss", "reconstruction", "mll_per_point", "val_one_step", "gp_lr", "lengthscale",
            "outputscale", "noise", "epoch_time_s")
    state = {"epoch": 0, "history": {k: [] for k in keys}, "best": float("inf"), "best_epoch": 0,
             "best_model": cpu_state(model)}
    settings = checkpoint_settings(env_id, train, val, config, init_from)
    path = checkpoint_path(checkpoint)
    if path is not None and path.exists():
        saved = load_checkpoint(path, settings)
        model.load_state_dict(saved["model"])
        opt_nets.load_state_dict(saved["opt_nets"])
        opt_gp.load_state_dict(saved["opt_gp"])
        generator.set_state(saved["generator"])
        state = {k: saved[k] for k in state}
    fn = OBJECTIVES[config.objective]
    prediction = config.prediction
    bar = tqdm(range(state["epoch"], epochs), desc=f"joint {config.objective}", initial=state["epoch"],
               total=epochs, disable=not progress, leave=False)
    for epoch in bar:
        t0 = time.perf_counter()
        lr_gp = logistic_lr(epoch, *config.gp_lr, turn_epoch=turn)
        for group in opt_gp.param_groups:
            group["lr"] = lr_gp
        model.train()
        sums, steps = np.zeros(3), 0
        for idx in torch.randperm(N, generator=generator).split(batch):
            if len(idx) < max(4, batch // 2) and steps > 0:
                continue                                 # drop a small remainder batch
            i, t = idx // T, idx % T
            extra = {name: v for name, v in (("prediction", prediction), ("motion", config.motion)) if v}
            if config.svgp_scale != "all":
                extra["svgp_scale"] = config.svgp_scale
            if steps_ahead:             # windows of k steps: (W, k + 1) observations, (W, k) actions
                W = batch // 4
                wi = torch.randint(n, (W, 1), generator=generator)
                wt = torch.randint(T - steps_ahead + 1, (W, 1), generator=generator) + torch.arange(steps_ahead + 1)
                extra.update(multistep=config.multistep_weight, windows=(obs[wi, wt], acts[wi, wt[:, :-1]]))
            if config.reward:
                extra.update(reward=config.reward, rewards=rewards[i, t])
            terms = fn(model, obs[i, t], acts[i, t], obs[i, t + 1], N, generator, **extra)
            opt_nets.zero_grad()
            opt_gp.zero_grad()
            terms["loss"].backward()
            opt_nets.step()
            opt_gp.step()
            sums += [float(terms["loss"].detach()), float(terms["reconstruction"]) / N,
                     float(terms.get("mll_per_point", torch.zeros(1)).sum())]
            steps += 1
        set_evidence()
        val_err = one_step_image_error(model, val_obs, val.actions, val.frames)
        gp = model.gp_dynamics.gp
        h = state["history"]
        for k, v in zip(keys[:3], sums / steps):
            h[k].append(float(v))
        h["val_one_step"].append(val_err)
        h["gp_lr"].append(lr_gp)
        for k in ("lengthscale", "outputscale", "noise"):
            h[k].append(getattr(gp, k).detach().cpu().numpy())
        if not np.isfinite(val_err):
            raise FloatingPointError(f"validation error is {val_err} after epoch {epoch + 1}")
        if val_err < state["best"]:
            state.update(best=val_err, best_epoch=epoch + 1, best_model=cpu_state(model))
        h["epoch_time_s"].append(time.perf_counter() - t0)
        state["epoch"] = epoch + 1
        bar.set_postfix(loss=f"{h['loss'][-1]:.2f}", val=f"{val_err:.1f}", best=state["best_epoch"])
        if path is not None:
            save_checkpoint({**state, **settings, "model": cpu_state(model),
                             "opt_nets": opt_nets.state_dict(), "opt_gp": opt_gp.state_dict(),
                             "generator": generator.get_state()}, path)
    model.to("cpu").load_state_dict(state["best_model"])
    obs, acts = obs.cpu(), acts.cpu()
    set_evidence()
    model.eval()
    history = {k: np.asarray(v) for k, v in state["history"].items()}
    history["best_epoch"] = state["best_epoch"]
    return model, history


