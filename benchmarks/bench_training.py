"""Training throughput: the vectorised ELBO against a naive per-time-step loop, and fp32 against
bf16 autocast (not a test; ratios measured in one run).

Both paths compute the same loss (checked on one batch with shared latent noise before timing)
and take Adam steps on FetchPush-sized batches: 32 sequences of 50 steps, obs_dim 28, act_dim 3,
latent dim 16, 20 skills, 256-wide encoder. The naive path encodes one time step at a time,
rebuilds each integrator window from a Python list of past latents and loops over skills; the
vectorised path is :meth:`SwitchingSkillModel.loss` (all steps at once, windows by cumulative sums).

The precision comparison times the same vectorised Adam step in fp32 and under
``torch.autocast("cpu", dtype=torch.bfloat16)`` (what ``TrainConfig(precision="bf16")`` does),
at FetchPush batch sizes of ``--bf16-batches`` sequences, and prints samples/s and the ratio.

    .venv/bin/python benchmarks/bench_training.py [--steps 20] [--lstm] [--head pi] [--bf16-batches 16,64,256]
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from latentpi_lite import config
from latentpi_lite.core.devices import native_bf16
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig


def naive_loss(model: SwitchingSkillModel, obs: torch.Tensor, actions: torch.Tensor,
               mask: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """``-ELBO`` per valid step, one time step and one skill at a time (latent heads only).

    ``obs (B, T, obs_dim)``, ``actions (B, T, m)``, ``mask (B, T)`` bool, ``noise (S, B, T, d)``.
    """
    cfg = model.cfg
    n_samples, batch, n_steps, _ = noise.shape
    window = cfg.integral_window
    lstm_state = None
    past_latents: list[torch.Tensor] = []                                 # z_t, each (S, B, d)
    total = torch.zeros(())
    for t in range(n_steps):
        obs_t = model.normalizer(obs[:, t:t + 1])
        features = model.encoder.mlp(obs_t)
        if model.encoder.lstm is not None:
            features, lstm_state = model.encoder.lstm(features, lstm_state)
        mean, raw_std = model.encoder.out(features[:, 0]).chunk(2, dim=-1)
        std = torch.nn.functional.softplus(raw_std) + cfg.latent_std_floor
        latent = mean + std * noise[:, :, t]                               # (S, B, d)
        past_latents.append(latent)
        decoded_mean, decoded_std = model.decoder(latent)
        reconstruction = torch.distributions.Normal(decoded_mean, decoded_std).log_prob(obs_t[:, 0]).sum(-1)
        reconstruction = reconstruction - model.normalizer.std.log().sum()
        kl_latent = (0.5 * (mean ** 2 + std ** 2 - 1) - std.log()).sum(-1)
        log_prior = torch.log_softmax(model.switcher(latent), -1)          # (S, B, C)
        stds = model.action_stds(latent)                                   # (S, B, C, m)
        # The window: the last W latents at valid steps of this sequence.
        window_latents = [z * mask[:, s, None] for s, z in enumerate(past_latents)][-window:]
        window_count = mask[:, max(0, t - window + 1): t + 1].float().sum(-1)          # (B,)
        joint = []
        for skill in range(cfg.n_skills):
            goal = model.skills.goals[skill]
            mean_action = (goal - latent) @ model.skills.gain_p[skill].T
            if model.skills.gain_i is not None:
                error_sum = window_count[:, None] * goal - sum(window_latents)
                mean_action = mean_action + error_sum @ model.skills.gain_i[skill].T
            log_normal = torch.distributions.Normal(mean_action, stds[:, :, skill]).log_prob(actions[:, t]).sum(-1)
            joint.append(log_prior[..., skill] + log_normal)
        log_mixture = torch.logsumexp(torch.stack(joint, -1), -1)          # = action - KL(q(delta)||p)
        elbo_t = (reconstruction + log_mixture).mean(0) - kl_latent
        total = total + (elbo_t * mask[:, t]).sum()
    return -total / mask.sum()


def throughput(step, n_steps: int, batch: int) -> float:
    step()                                                                 # warm-up
    start = time.perf_counter()
    for _ in range(n_steps):
        step()
    return n_steps * batch / (time.perf_counter() - start)


def precision_throughput(cfg: ModelConfig, batch: int, length: int, n_steps: int) -> tuple[float, float]:
    """Sequences/s of the vectorised Adam step in fp32 and under bf16 autocast, one model each,
    the two timed alternately (best of 3 rounds, so a busy neighbour hurts both alike)."""
    rates = {False: [], True: []}
    steps = {}
    for bf16 in (False, True):
        config.set_seed(0)
        model = SwitchingSkillModel(cfg)
        obs = torch.randn(batch, length, cfg.obs_dim)
        actions = torch.tanh(torch.randn(batch, length, cfg.act_dim))
        mask = torch.ones(batch, length, dtype=torch.bool)
        model.normalizer.fit(obs, mask)
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)

        def step(model=model, optimiser=optimiser, obs=obs, actions=actions, mask=mask, bf16=bf16):
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss, _ = model.loss(obs, actions, mask)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()

        steps[bf16] = step
    for _ in range(3):
        for bf16 in (False, True):
            rates[bf16].append(throughput(steps[bf16], n_steps, batch))
    return max(rates[False]), max(rates[True])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20, help="timed Adam steps per path")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--length", type=int, default=50, help="time steps per sequence")
    parser.add_argument("--head", choices=["pi", "p"], default="pi")
    parser.add_argument("--lstm", action="store_true", help="LSTM encoder (the letter model's shape)")
    parser.add_argument("--bf16-batches", default="16,64,256",
                        help="comma-separated batch sizes (sequences) for the fp32 / bf16 comparison")
    args = parser.parse_args()

    config.set_seed(0)
    cfg = ModelConfig(obs_dim=28, act_dim=3, head=args.head, use_lstm=args.lstm)
    model = SwitchingSkillModel(cfg)
    obs = torch.randn(args.batch, args.length, cfg.obs_dim)
    actions = torch.tanh(torch.randn(args.batch, args.length, cfg.act_dim))
    mask = torch.ones(args.batch, args.length, dtype=torch.bool)
    mask[::4, args.length * 3 // 4:] = False                               # some padded sequences
    model.normalizer.fit(obs, mask)
    noise = torch.randn(1, args.batch, args.length, cfg.latent_dim)

    with torch.no_grad():
        vectorised_value, _ = model.loss(obs, actions, mask, noise=noise)
        naive_value = naive_loss(model, obs, actions, mask, noise)
    if not math.isclose(float(vectorised_value), float(naive_value), rel_tol=1e-4, abs_tol=1e-4):
        raise SystemExit(f"the two paths disagree: vectorised {float(vectorised_value)}, naive {float(naive_value)}")

    optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)

    def vectorised_step():
        loss, _ = model.loss(obs, actions, mask)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    def naive_step():
        loss = naive_loss(model, obs, actions, mask, torch.randn_like(noise))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    fast = throughput(vectorised_step, args.steps, args.batch)
    slow = throughput(naive_step, args.steps, args.batch)
    print(f"head={args.head} lstm={args.lstm} batch={args.batch}x{args.length} steps, "
          f"torch threads={torch.get_num_threads()}")
    print(f"losses agree: vectorised {float(vectorised_value):.5f} naive {float(naive_value):.5f}")
    print(f"vectorised: {fast:8.1f} sequences/s")
    print(f"naive loop: {slow:8.1f} sequences/s")
    print(f"speed-up:   {fast / slow:8.1f}x")
    print(f"native bf16 on this CPU: {native_bf16(torch.device('cpu'))}")
    for batch in (int(size) for size in args.bf16_batches.split(",")):
        fp32_rate, bf16_rate = precision_throughput(cfg, batch, args.length, args.steps)
        print(f"batch {batch:4d}: fp32 {fp32_rate:8.1f} sequences/s, bf16 {bf16_rate:8.1f} sequences/s, "
              f"bf16 {bf16_rate / fp32_rate:.2f}x")


if __name__ == "__main__":
    main()
