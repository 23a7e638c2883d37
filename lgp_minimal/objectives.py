"""Training objectives of the latent GP dynamics model (Section 4.4) and the GP learning-rate
schedule of Section 5.7.2.

A batch holds B transitions (o_{t-1}, a_{t-1}, o_t) drawn from a training set of T transitions.
The observation model is a Gaussian with unit variance around the decoder's output (Section 4.4),
so log p(o | s) = -1/2 ||o - dec(s)||^2 up to the constant -n/2 log(2 pi), which is left out of
every reported value (n = 24576 pixel values; it does not change any gradient).

- ``mll_objective``: Eq. (4.4.15) with the subset-of-data approximation, Eqs. (4.4.17)-(4.4.19):
      I   = T/B sum_{t in B} log p(o_t | s_t),                 s_t ~ q(s_t | o_t)
      II  = T/B sum_{t in B} h(q(s_t | o_t))                   (probabilistic encoder only)
      III = sum_e log p(s_B^(e) | s_{B-1}, a_{B-1})            the GP MLL (3.3.13) of the batch
  plus the log Gamma priors of Section 5.7.2 on the GP hyperparameters; the loss is
  -(I + II + III + log prior) / T plus the signal-to-noise penalty (5.4.1) per GP. Beyond the
  thesis, ``prediction > 0`` adds a one-step prediction term (decode the GP's prediction of s_t
  and score it against o_t, see the function), which the Section 5.7 chapter needs at laptop
  budgets to learn the velocity. ``motion > 0`` adds the motion term of ``autoencoders`` (chapter
  5.5) to term I: - lambda T/B sum ||(x_t - x_{t-1}) - (i_t - i_{t-1})||^2 on the reconstruction
  x = dec(s_t) of o_t = (i_t, i_{t-1}), the frame difference's share of the loss raised by lambda.
  With a sparse GP (``sparse_gp.SparseGP``, beyond the thesis: its Chapter 6's first proposal),
  III is the SVGP bound of the batch scaled to all T points, N/B sum_i E_q log p(s_t | f) - KL,
  instead of the subset-of-data MLL (or, ``svgp_scale="batch"``, B/T of it: the weight of the
  thesis's III); the prediction term stays the exact GP's predictive from the batch's first half
  with the model's hyperparameters, so that the sparse model differs from the book's in III only.
  Two more of the thesis's Chapter 6 proposals, each off by default: ``multistep > 0`` adds the
  k-step term of :func:`multistep_log_likelihood` (windows of k steps predicted by the model's own
  mean propagation, scored on the decoded images and on the encodings), and ``reward > 0`` the
  reward model's Gaussian log-likelihood of the batch's rewards, its gradient reaching the encoder.
- ``kl_objective``: Eq. (4.4.6) with the probabilistic encoder, plus the KL to N(0, I) of
  Section 4.4.1. The GP predictive p(s_t | s_{t-1}, a_{t-1}) needs evidence: half of the batch
  is the evidence (its sampled latents, gradients flowing through them) and the KL is taken on
  the other half, so no point predicts itself. Scaled to T like the MLL objective.

Both return a dict of tensors: ``loss`` (minimise) and the terms, for logging.
"""
from __future__ import annotations

import math

import torch

from .autoencoders import gaussian_kl, motion_error, reparametrize
from .kernels import rbf
from .gp import IdentityMean
from .mll import ExactMLL
from .posterior import posterior
from .priors import snr_penalty
from .sparse_gp import SparseGP

LOG_2PI_E = math.log(2 * math.pi * math.e)


def logistic_lr(t, eta0: float = 1e-5, eta_star: float = 0.05, turn_epoch: float = 1000.0) -> float:
    """The GP learning rate at epoch t, Eq. (5.7.1):

        eta(t) = eta* eta0 / (eta0 + (eta* - eta0) exp(-eta* k t)).

    The thesis's k is garbled; it wants the turning point at epoch E with eta(E) ~ eta*/2 and
    eta(2E) ~ eta*. Solving eta(E) = eta*/2 exactly:
        2 eta0 = eta0 + (eta* - eta0) exp(-eta* k E)  =>  exp(-eta* k E) = eta0 / (eta* - eta0)
        =>  k = log(S - 1) / (E eta*),  S := eta* / eta0
    (the thesis's "log(S / (a - 1)) / (E S)" read as log(S - 1) / (E eta*)). Then
    exp(-eta* k 2E) = (eta0 / (eta* - eta0))^2 and eta(2E) = eta* - eta0 exactly, so
    eta(0) = eta0, eta(E) = eta*/2, eta(2E) = eta* - eta0 ~ eta*, and eta -> eta* as t -> inf.
    """
    if not (0 < eta0 < eta_star):
        raise ValueError(f"need 0 < eta0 < eta_star, got eta0={eta0}, eta_star={eta_star}")
    if not turn_epoch > 0:
        raise ValueError(f"turn_epoch must be > 0, got {turn_epoch}")
    if t < 0:
        raise ValueError(f"t must be >= 0, got {t}")
    k = math.log(eta_star / eta0 - 1.0) / (turn_epoch * eta_star)
    return eta_star * eta0 / (eta0 + (eta_star - eta0) * math.exp(-eta_star * k * t))


def gaussian_entropy(logvar: torch.Tensor) -> torch.Tensor:
    """Differential entropy of N(mu, diag exp(logvar)) per row, Eq. (4.4.16):
    h = S/2 log(2 pi e) + 1/2 sum_j log sigma_j^2; (B, S) -> (B,)."""
    return 0.5 * logvar.shape[-1] * LOG_2PI_E + 0.5 * logvar.sum(-1)


def gaussian_log_likelihood(obs: torch.Tensor, decoded: torch.Tensor) -> torch.Tensor:
    """log N(o; dec(s), I) without its constant: -1/2 sum of squared pixel errors, (B,)."""
    return -0.5 * (obs - decoded).flatten(1).square().sum(-1)


def _encode(encoder, obs, generator):
    """Latent sample, and (mean, logvar) or None for a deterministic (Dirac) encoder."""
    out = encoder(obs)
    if isinstance(out, tuple):
        mean, logvar = out
        return reparametrize(mean, logvar, generator), (mean, logvar)
    return out, None


def _gp_terms(dynamics, priors: bool, penalty: bool):
    """The GP dynamics model's own log hyperpriors and signal-to-noise penalty (``GPDynamics``'s
    settings; Section 5.7.2 uses Section 5.6's), each switched off by its flag."""
    gp = dynamics.require_gp()
    log_prior = dynamics.log_prior() if priors else gp.raw_noise.new_zeros(())
    pen = (snr_penalty(gp.outputscale, gp.noise).sum() if penalty and dynamics.snr_penalty
           else log_prior.new_zeros(()))
    return log_prior, pen


def batch_mll(gp, states, actions, next_states) -> torch.Tensor:
    """GP marginal log-likelihood (3.3.13) of a batch of latent transitions with the identity
    mean and ``gp``'s hyperparameters, differentiable in the latents: (E,)."""
    x = torch.cat([states, actions], -1).to(gp.raw_noise.dtype)
    r = (next_states.to(x.dtype) - states.to(x.dtype)).mT                 # (E, B) y - mu(x)
    return ExactMLL.apply(x, r, gp.lengthscale, gp.outputscale, gp.noise)


def mll_objective(model, obs, actions, next_obs, n_total: int, generator=None,
                  priors: bool = True, penalty: bool = True,
                  prediction: float = 0.0, motion: float = 0.0,
                  svgp_scale: str = "all", windows: tuple | None = None, multistep: float = 0.0,
                  rewards: torch.Tensor | None = None, reward: float = 0.0) -> dict[str, torch.Tensor]:
    """Eq. (4.4.15) on a batch, Eqs. (4.4.17)-(4.4.19). See the module docstring.

    Args:
        model: ``LatentGPDynamics`` (encoder, decoder, and ``gp_dynamics.gp`` for the
            hyperparameters). obs, next_obs: (B, 6, 64, 64); actions (B, A).
        n_total: T, the number of transitions in the training set (the T / B scaling).
        prediction: weight of a one-step *prediction* term (beyond the thesis, the multi-step
            idea of its Chapter 6 with one step): with the first half of the batch as the GP's
            evidence, the GP's predicted mean for the second half is decoded and scored against
            o_t like the reconstruction, T / (B/2) sum log p(o_t | dec(E[s_t | s_{t-1}, a_{t-1}])).
            It rewards latents from which the GP *and* the decoder can tell the next image, so
            the velocity must be in them. 0 (the default) is the thesis's objective.
        motion: weight lambda of the motion term on the reconstruction of o_t (beyond the thesis;
            the module docstring); 0 (the default) leaves it out.
        svgp_scale: with a sparse GP, "all" (term III is the SVGP bound of all T transitions) or
            "batch" (B/T of it, the weight of the subset-of-data III of one minibatch).
        windows, multistep: weight and data of the k-step term (:func:`multistep_log_likelihood`,
            beyond the thesis): windows = (observations (W, k + 1, 6, 64, 64), actions (W, k, A)),
            k consecutive steps each, predicted with the batch's transitions as the GP's evidence.
        rewards, reward: the batch's rewards r(s_{t-1}, a_{t-1}) (B,) and the weight of the reward
            term: the model's ``reward_model`` trained with the rest (beyond the thesis, its
            Chapter 6's proposal), T/B sum -1/2 (r - r_hat(s_{t-1}, a_{t-1}))^2, a Gaussian of unit
            variance as the images', its gradient reaching the encoder.
    """
    B = obs.shape[0]
    _check_batch(obs, actions, next_obs, n_total)
    gp = model.gp_dynamics.gp
    s_prev, _ = _encode(model.encoder, obs, generator)
    s_next, q_next = _encode(model.encoder, next_obs, generator)
    scale = n_total / B
    decoded_next = model.decoder(s_next)
    rec = scale * gaussian_log_likelihood(next_obs, decoded_next).sum()                  # I
    ent = scale * gaussian_entropy(q_next[1]).sum() if q_next is not None else rec.new_zeros(())  # II
    sparse = isinstance(gp, SparseGP)
    if sparse:                    # III with inducing inputs: the SVGP bound, scaled to all T points
        x = torch.cat([s_prev, actions.to(s_prev.dtype)], -1)
        mll = gp.elbo(x, s_next, n_total)
        if svgp_scale == "batch":
            mll = mll * (B / n_total)
        elif svgp_scale != "all":
            raise ValueError(f"svgp_scale must be 'all' or 'batch', got {svgp_scale!r}")
    else:
        mll = batch_mll(gp, s_prev, actions.to(s_prev.dtype), s_next)                  # III (E,)
    log_prior, pen = _gp_terms(model.gp_dynamics, priors, penalty)
    pred = rec.new_zeros(())
    if prediction:
        h = B // 2
        x = torch.cat([s_prev, actions.to(s_prev.dtype)], -1).to(gp.raw_noise.dtype)
        mean_p, _ = gp_predictive(gp, x[:h], s_next[:h].to(x.dtype), x[h:])
        decoded = model.decoder(mean_p.to(s_next.dtype))
        pred = n_total / (B - h) * gaussian_log_likelihood(next_obs[h:], decoded).sum()
    loss = -(rec.double() + ent.double() + mll.sum() + log_prior + prediction * pred.double()) / n_total + pen
    mot = rec.new_zeros(())
    if motion:
        mot = scale * motion_error(decoded_next, next_obs).sum()
        loss = loss + motion * mot.double() / n_total
    steps = {"image": rec.new_zeros(()), "latent": rec.new_zeros(())}
    if multistep:
        if windows is None:
            raise ValueError("multistep > 0 needs windows=(observations (W, k + 1, 6, 64, 64), actions (W, k, A))")
        x = torch.cat([s_prev, actions.to(s_prev.dtype)], -1).to(gp.raw_noise.dtype)
        steps = multistep_log_likelihood(model, x, s_next.to(x.dtype), *windows, n_total)
        loss = loss - multistep * (steps["image"] + steps["latent"]) / n_total
    rew = rec.new_zeros(())
    if reward:
        if rewards is None or getattr(model, "reward_model", None) is None:
            raise ValueError("reward > 0 needs the batch's rewards and a model with a reward_model "
                             "(latent_training.new_latent_model(..., reward_hidden=100))")
        predicted = model.reward_model(s_prev, actions.to(s_prev.dtype))
        rew = scale * (-0.5 * (rewards.to(predicted.dtype) - predicted).square().sum())
        loss = loss - reward * rew.double() / n_total
    return {"loss": loss, "reconstruction": rec.detach(), "entropy": ent.detach(),
            "mll": mll.detach(), "mll_per_point": mll.detach() / (n_total if sparse and svgp_scale == "all" else B), "penalty": pen.detach(),
            "prediction": pred.detach(), "motion": mot.detach(), "multistep_image": steps["image"].detach(),
            "multistep_latent": steps["latent"].detach(), "reward": rew.detach()}


def multistep_log_likelihood(model, x_train, y_train, window_obs, window_actions, n_total: int) -> dict:
    """The k-step term (beyond the thesis: the "multi-step predictions in the training objective"
    of its Chapter 6, PlaNet's overshooting with mean propagation in place of sampling).

    For W windows (o_t, a_t, o_{t+1}, ..., a_{t+k-1}, o_{t+k}) the model's own propagation
    (Section 4.6.1) starts at the encoding s^_0 = enc(o_t) and follows the GP's predictive mean
    with the batch's transitions (x_train (B, S + A), y_train (B, S)) as its evidence:

        s^_j = m(s^_{j-1}, a_{t+j-1}),   (m_j, v_j) = the GP predictive (3.3.11) at (s^_{j-1}, a_{t+j-1}).

    Two log-likelihoods score the k predictions, each the mean over j = 1..k of a sum over the
    windows scaled to the T training transitions (T / W), like term I:

        image  = T/W 1/k sum_w sum_j log N(o_{t+j}; dec(s^_j), I)            (the decoded prediction)
        latent = T/W 1/k sum_w sum_j log N(enc(o_{t+j}); m_j, diag v_j)      (the encoding it should reach)

    With k = 1 the image term is the one-step prediction term of :func:`mll_objective` (with all
    of the batch as evidence) and the latent term is the GP's predictive density of the next
    encoding. Gradients reach the encoder (through s^_0 and the encodings), the decoder and the
    GP's hyperparameters. The predictive density drops log 2 pi: -1/2 (log v + (s - m)^2 / v).
    Returns {"image": (), "latent": ()}.
    """
    W, K1 = window_obs.shape[:2]
    k = K1 - 1
    if k < 1 or window_actions.shape[:2] != (W, k):
        raise ValueError(f"windows need observations (W, k + 1, ...) and actions (W, k, A) with k >= 1, got "
                         f"{tuple(window_obs.shape)} and {tuple(window_actions.shape)}")
    gp = model.gp_dynamics.gp
    encoded, _ = _encode(model.encoder, window_obs.flatten(0, 1), None)
    encoded = encoded.reshape(W, K1, -1).to(x_train.dtype)                              # (W, k + 1, S)
    state = encoded[:, 0]
    predicted, latent = [], x_train.new_zeros(())
    for j in range(k):
        x = torch.cat([state, window_actions[:, j].to(state.dtype)], -1)
        mean, var = gp_predictive(gp, x_train, y_train, x)                              # (W, S) each
        target = encoded[:, j + 1]
        latent = latent - 0.5 * (var.log() + (target - mean).square() / var).sum()
        predicted.append(mean)
        state = mean
    states = torch.stack(predicted, 1)                                                  # (W, k, S)
    decoded = model.decoder(states.flatten(0, 1).to(window_obs.dtype))                  # (W k, 6, H, W)
    image = gaussian_log_likelihood(window_obs[:, 1:].flatten(0, 1), decoded).sum()
    scale = n_total / (W * k)
    return {"image": scale * image.double(), "latent": scale * latent}


def gp_predictive(gp, x_train, y_train, x_test):
    """The identity-mean GP's predictive N(mean, var) (noise included) at x_test given evidence
    (x_train (N, S + A), y_train (N, S)) and ``gp``'s hyperparameters, Eq. (3.3.11);
    differentiable in all arguments and hyperparameters.

    The factorisation is ``posterior.posterior``'s on the batch as the evidence; the mean sums
    K_*^T alpha elementwise and the variance is floored at the noise bound after adding the noise
    (``Posterior.predict`` uses a matrix product and floors before): the same formula in the
    order the book's joint models were trained with, kept so that they reproduce bit for bit."""
    S = y_train.shape[-1]
    post = posterior(x_train, y_train, gp.lengthscale, gp.outputscale, gp.noise, IdentityMean(S))
    alpha = post.alpha.unsqueeze(-1)                                                    # (E, N, 1)
    Ks = rbf(x_train, x_test, gp.lengthscale, gp.outputscale)                          # (E, N, M)
    mean = x_test[:, :S] + (Ks * alpha).sum(-2).mT                                     # (M, S)
    v = torch.linalg.solve_triangular(post.L, Ks, upper=False)                         # (E, N, M)
    var = (gp.outputscale[:, None] - v.square().sum(-2) + gp.noise[:, None]).mT        # (M, S)
    return mean, var.clamp_min(gp.noise_bound)


def kl_objective(model, obs, actions, next_obs, n_total: int, generator=None,
                 priors: bool = True, penalty: bool = True) -> dict[str, torch.Tensor]:
    """Eq. (4.4.6) on a batch with the probabilistic encoder, plus KL(q || N(0, I)).

    The first half of the batch is the GP's evidence, the KL of the latent state prediction is
    taken on the second half (each term scaled to the T transitions of the training set).
    """
    B = obs.shape[0]
    _check_batch(obs, actions, next_obs, n_total)
    if B < 4:
        raise ValueError(f"kl_objective needs a batch of at least 4 transitions (half is the GP's "
                         f"evidence), got {B}")
    gp = model.gp_dynamics.gp
    if isinstance(gp, SparseGP):
        raise ValueError("kl_objective takes the exact GP's batch predictive; train a sparse GP "
                         "with the MLL objective (objective='mll')")
    s_prev, _ = _encode(model.encoder, obs, generator)
    s_next, q_next = _encode(model.encoder, next_obs, generator)
    if q_next is None:
        raise ValueError("kl_objective needs the probabilistic encoder (Encoder(probabilistic=True))")
    rec = (n_total / B) * gaussian_log_likelihood(next_obs, model.decoder(s_next)).sum()
    h = B // 2
    dt = gp.raw_noise.dtype
    x = torch.cat([s_prev, actions.to(s_prev.dtype)], -1).to(dt)
    mean_p, var_p = gp_predictive(gp, x[:h], s_next[:h].to(dt), x[h:])
    m_q, lv_q = q_next[0][h:].to(dt), q_next[1][h:].to(dt)
    # KL(N(m_q, v_q) || N(mean_p, var_p)) for diagonal Gaussians, summed over latent dimensions
    kl_pred = 0.5 * (torch.log(var_p) - lv_q + (lv_q.exp() + (m_q - mean_p) ** 2) / var_p - 1).sum(-1)
    kl_pred = (n_total / (B - h)) * kl_pred.sum()
    kl_prior = (n_total / B) * gaussian_kl(*q_next).sum()
    log_prior, pen = _gp_terms(model.gp_dynamics, priors, penalty)
    loss = -(rec.double() - kl_pred - kl_prior.double() + log_prior) / n_total + pen
    return {"loss": loss, "reconstruction": rec.detach(), "kl_prediction": kl_pred.detach(),
            "kl_prior": kl_prior.detach(), "penalty": pen.detach()}


def _check_batch(obs, actions, next_obs, n_total):
    if obs.shape != next_obs.shape or obs.ndim != 4:
        raise ValueError(f"obs and next_obs must both be (B, 6, 64, 64), got {tuple(obs.shape)} "
                         f"and {tuple(next_obs.shape)}")
    if actions.ndim != 2 or actions.shape[0] != obs.shape[0]:
        raise ValueError(f"actions must be (B, A) with B = {obs.shape[0]}, got {tuple(actions.shape)}")
    if not (isinstance(n_total, int) and n_total >= obs.shape[0]):
        raise ValueError(f"n_total (T, transitions in the training set) must be an integer >= the "
                         f"batch size {obs.shape[0]}, got {n_total!r}")
