"""The generic, task-agnostic trainer for :class:`latentpi_lite.core.model.SwitchingSkillModel`.

Input is a set of padded sequences with masks: ``obs (N, T, obs_dim)``, ``actions (N, T, act_dim)``,
``mask (N, T)`` bool (True on real steps, padding after them). FetchPush demos are 50-step
episodes (all True); letters are variable-length and padded. ::

    trainer = Trainer(ModelConfig(obs_dim=28, act_dim=3, head="pi"), TrainConfig(seed=0))
    history = trainer.fit(obs, actions, mask)
    trainer.save("model.pt")                 # + model.pt.json, both written atomically
    policy = Trainer.load("model.pt").policy()

Adam on minibatches of whole sequences (every step of a batch is encoded at once, the windowed
integrals come from cumulative sums), a seeded validation split of whole sequences, early stopping
on the validation loss, and the best epoch's parameters restored at the end.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import math
import pickle
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import torch

from latentpi_lite import config, provenance
from latentpi_lite.core.devices import check_device, native_bf16
from latentpi_lite.core.inputs import check_sequences
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.policy import SkillPolicy
from latentpi_lite import validate

_FORMAT = "latentpi_lite.trainer/1"
SELECT_BY = ("loss", "action")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings. The defaults are the predecessor's budget; each experiment sets the
    sizes of its profiles (quick/full) explicitly."""

    learning_rate: float = 1e-3                         # Adam step (predecessor: 1e-4; why: docs/decisions.md, 'Core')
    batch_size: int = 32                                # sequences per minibatch (predecessor: 32)
    max_epochs: int = 1000             # the predecessor's; experiments set their own (their profiles)
    # Adam updates at most (0: no limit but max_epochs): a budget that does not depend on the data
    # size; the run stops after the epoch in which it is reached.
    max_updates: int = 0
    patience: int = 100                # early stopping: epochs without validation gain
    val_fraction: float = 0.1                           # share of sequences held out (at least 1 if N >= 2)
    grad_clip_norm: float = 100.0                       # global gradient-norm clip (predecessor's letters: 100)
    weight_decay: float = 0.0                           # Adam L2 penalty; 0 = plain Adam
    seed: int = 0                                       # seeds init, split, shuffles and latent samples
    device: str = "auto"                                # "auto" = CUDA when available, else CPU
    # Which validation number picks the kept epoch: "loss" (-ELBO) or "action" (-log p(u | z), the
    # action term alone: the predecessor chose by validation action loss). Same for bc / mdn.
    select_by: str = "loss"
    # Network arithmetic in training steps: "fp32"; "bf16" (torch.autocast: the MLPs and LSTM in
    # bfloat16, the controller heads, likelihoods, KLs and reductions in fp32); "auto" = bf16 where
    # the device has native bfloat16 (CUDA with bf16, a CPU with AMX or AVX512-BF16), else fp32.
    precision: str = "fp32"
    # Learning-rate schedule over the planned updates (max_epochs x minibatches per epoch):
    # "constant", or "cosine": a linear warm-up over warmup_fraction of them, then a cosine decay to 0.
    schedule: str = "constant"
    warmup_fraction: float = 0.0
    # An exponential moving average of the parameters (torch.optim.swa_utils, decay per update;
    # 0 = none). With it, validation, early stopping and the kept parameters use the average.
    ema_decay: float = 0.0
    # torch's intra-op CPU threads while training (set by :meth:`Trainer.fit`, restored after): the
    # thread count changes how reductions round, so one seed gives one model only at one count.
    threads: int = 1

    def __post_init__(self) -> None:
        def number(value: Any) -> bool:
            return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
                and math.isfinite(value)

        def count(value: Any) -> bool:
            return isinstance(value, (int, np.integer)) and not isinstance(value, bool)

        checks = {
            "learning_rate": number(self.learning_rate) and self.learning_rate > 0,
            "batch_size": count(self.batch_size) and self.batch_size >= 1,
            "max_epochs": count(self.max_epochs) and self.max_epochs >= 1,
            "max_updates": count(self.max_updates) and self.max_updates >= 0,
            "patience": count(self.patience) and self.patience >= 1,
            "val_fraction": number(self.val_fraction) and 0 <= self.val_fraction < 1,
            "grad_clip_norm": number(self.grad_clip_norm) and self.grad_clip_norm > 0,
            "weight_decay": number(self.weight_decay) and self.weight_decay >= 0,
            "seed": count(self.seed) and self.seed >= 0,
            "select_by": isinstance(self.select_by, str) and self.select_by in SELECT_BY,
            "precision": isinstance(self.precision, str) and self.precision in PRECISIONS,
            "schedule": isinstance(self.schedule, str) and self.schedule in SCHEDULES,
            "warmup_fraction": number(self.warmup_fraction) and 0 <= self.warmup_fraction < 1,
            "ema_decay": number(self.ema_decay) and 0 <= self.ema_decay < 1,
            "threads": count(self.threads) and self.threads >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"TrainConfig.{name} is invalid: {getattr(self, name)!r}")
        if not isinstance(self.device, str):
            raise ValueError(f"TrainConfig.device must be a string such as 'auto', 'cpu' or 'cuda:0', "
                             f"got {self.device!r}")
        if self.device != "auto":
            check_device(self.device)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict; ``threads`` only when it is not the default 1 (so the keys and
        records of jobs made before it was a setting, all trained on one thread, read the same)."""
        values = dataclasses.asdict(self)
        if values["threads"] == 1:
            del values["threads"]
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "TrainConfig":
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown TrainConfig fields {sorted(unknown)}")
        return cls(**values)

    def resolved_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return check_device(self.device)

    def resolved_precision(self, device: torch.device) -> str:
        """``"fp32"`` or ``"bf16"``: what ``precision`` means on ``device``."""
        if self.precision == "auto":
            return "bf16" if native_bf16(device) else "fp32"
        return self.precision


PRECISIONS = ("fp32", "bf16", "auto")
SCHEDULES = ("constant", "cosine")


def learning_rate_factor(schedule: str, update: int, n_updates: int, warmup_fraction: float = 0.0) -> float:
    """The multiple of the base learning rate at ``update`` (0-based) of ``n_updates`` planned ones:
    1 for "constant"; for "cosine" ``(update + 1) / n_warmup`` during the warm-up, then
    ``0.5 (1 + cos(pi p))`` with ``p`` the share of the remaining updates done (1 at its start,
    0 at the last planned update)."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    if schedule == "constant":
        return 1.0
    if n_updates < 1 or not 0 <= update < n_updates:
        raise ValueError(f"update must be in [0, n_updates = {n_updates}), got {update}")
    n_warmup = int(round(warmup_fraction * n_updates))
    if update < n_warmup:
        return (update + 1) / n_warmup
    remaining = max(n_updates - n_warmup - 1, 1)
    return 0.5 * (1.0 + math.cos(math.pi * (update - n_warmup) / remaining))


@dataclass
class TrainHistory:
    """Per-epoch losses (per valid step) and the outcome of one :meth:`Trainer.fit`."""

    train_loss: list[float] = field(default_factory=list)       # mean minibatch loss of each epoch
    val_loss: list[float] = field(default_factory=list)         # full validation loss after each epoch
    train_terms: list[dict[str, float]] = field(default_factory=list)  # each ELBO term, epoch means
    val_terms: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = -1                                         # 0-based epoch whose parameters are kept
    best_val_loss: float = float("inf")                          # the kept epoch's selection score (select_by)
    stopped_early: bool = False
    n_train: int = 0
    n_val: int = 0
    val_indices: list[int] = field(default_factory=list)        # held-out sequences (rows of obs)
    wall_time_s: float = 0.0
    samples_per_s: float = 0.0                                   # training sequences per second
    precision: str = "fp32"                                      # the training steps' arithmetic
    threads: int = 1                                             # torch CPU threads while training
    learning_rates: list[float] = field(default_factory=list)   # the last update's learning rate, per epoch

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class _Run:
    """What one :meth:`Trainer.fit` carries from epoch to epoch."""

    obs: torch.Tensor                                    # (N, T, obs_dim), checked, on the device
    actions: torch.Tensor                                # (N, T, act_dim)
    mask: torch.Tensor                                   # (N, T) bool
    train_index: torch.Tensor                            # rows trained on
    val_index: torch.Tensor                              # rows held out
    optimiser: torch.optim.Optimizer
    shuffle_generator: torch.Generator                   # minibatch order
    noise_generator: torch.Generator                     # latent samples of the training ELBO
    use_bf16: bool                                       # the training steps' arithmetic
    n_epochs: int                                        # planned epochs
    n_updates: int                                       # planned updates (the schedule's span)
    wanted: set[int]                                     # update counts to snapshot
    history: TrainHistory
    average: Any                                         # the parameter average (AveragedModel) or None
    kept_model: torch.nn.Module                          # validated and kept: the model or its average
    best_state: dict[str, torch.Tensor]                  # the kept epoch's parameters
    n_updates_done: int = 0
    epochs_without_gain: int = 0


class Trainer:
    """Owns a model, its configs and its training history. See the module docstring."""

    def __init__(self, model_config: ModelConfig, train_config: TrainConfig | None = None) -> None:
        if not isinstance(model_config, ModelConfig):
            raise ValueError(f"model_config must be a ModelConfig, got {type(model_config).__name__}")
        self.model_config = model_config
        self.train_config = train_config if train_config is not None else TrainConfig()
        self.device = self.train_config.resolved_device()
        config.set_seed(int(self.train_config.seed))          # parameter init is seeded
        self.model = SwitchingSkillModel(model_config).to(self.device)
        self.history = TrainHistory()
        self.snapshots: dict[int, dict[str, torch.Tensor]] = {}     # see fit(snapshots=...)
        self.ema_snapshots: dict[int, dict[str, torch.Tensor]] = {}

    # ------------------------------------------------------------------ training
    def fit(self, obs: Any, actions: Any, mask: Any, progress: bool = False,
            snapshots: Sequence[int] = ()) -> TrainHistory:
        """Train on padded sequences with ``train_config.threads`` torch threads (the caller's count
        restored after); returns (and keeps) the :class:`TrainHistory`.

        ``snapshots``: Adam update counts (>= 1) after which the parameters are copied to the CPU
        into ``self.snapshots[count]`` (a state dict), e.g. for success-against-updates curves,
        and with ``ema_decay`` their average into ``self.ema_snapshots[count]``; counts the run
        never reaches are absent.

        ======= ==================== ===================================
        obs     ``(N, T, obs_dim)``  numpy or tensor
        actions ``(N, T, act_dim)``
        mask    ``(N, T)`` bool       True on real steps
        ======= ==================== ===================================
        """
        with config.torch_threads(self.train_config.threads):
            return self._fit(obs, actions, mask, progress, snapshots)

    def _fit(self, obs: Any, actions: Any, mask: Any, progress: bool, snapshots: Sequence[int]) -> TrainHistory:
        """The epochs of :meth:`fit`: one epoch's updates, validation, keeping the best, stopping."""
        run = self._start_run(obs, actions, mask, snapshots)
        start = time.perf_counter()
        iterator = range(run.n_epochs)
        if progress:
            from tqdm.auto import tqdm
            iterator = tqdm(iterator, desc=f"train {self.model_config.head}")
        for epoch in iterator:
            self._train_epoch(run)
            val_terms = self._validate(run)
            if progress:
                iterator.set_postfix(train=run.history.train_loss[-1], val=run.history.val_loss[-1])
            if not self._keep_if_best(run, val_terms, epoch) and self._out_of_patience(run):
                run.history.stopped_early = True
                break
        return self._finish_run(run, start)

    def _start_run(self, obs: Any, actions: Any, mask: Any, snapshots: Sequence[int]) -> _Run:
        """Checks the data, splits it (seeded), fits the normaliser and builds the optimiser, the
        generators and the parameter average."""
        cfg, tc = self.model_config, self.train_config
        wanted = _check_snapshots(snapshots)
        self.snapshots, self.ema_snapshots = {}, {}
        obs, actions, mask = check_sequences(obs, actions, mask, cfg.obs_dim, cfg.act_dim, self.device)
        n_sequences = obs.shape[0]
        rng = np.random.default_rng(int(tc.seed))
        order = rng.permutation(n_sequences)
        n_val = 0 if tc.val_fraction == 0 or n_sequences < 2 else max(1, round(tc.val_fraction * n_sequences))
        val_index = torch.as_tensor(np.sort(order[:n_val]), device=self.device)
        train_index = torch.as_tensor(np.sort(order[n_val:]), device=self.device)

        self.model.normalizer.fit(obs[train_index], mask[train_index])
        optimiser = torch.optim.Adam(self.model.parameters(), lr=tc.learning_rate,
                                     weight_decay=tc.weight_decay)
        shuffle_generator = torch.Generator().manual_seed(int(tc.seed))
        noise_generator = torch.Generator(device=self.device).manual_seed(int(tc.seed) + 1)

        use_bf16 = tc.resolved_precision(self.device) == "bf16"     # validation stays fp32
        per_epoch = math.ceil(len(train_index) / tc.batch_size)
        n_epochs = tc.max_epochs if not tc.max_updates else min(tc.max_epochs, math.ceil(tc.max_updates / per_epoch))
        history = TrainHistory(n_train=len(train_index), n_val=n_val, val_indices=val_index.tolist(),
                               precision="bf16" if use_bf16 else "fp32", threads=torch.get_num_threads())
        average = None
        if tc.ema_decay:
            from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

            average = AveragedModel(self.model, multi_avg_fn=get_ema_multi_avg_fn(tc.ema_decay), use_buffers=True)
        kept_model = self.model if average is None else average.module     # validated and kept
        return _Run(obs=obs, actions=actions, mask=mask, train_index=train_index, val_index=val_index,
                    optimiser=optimiser, shuffle_generator=shuffle_generator, noise_generator=noise_generator,
                    use_bf16=use_bf16, n_epochs=n_epochs, n_updates=n_epochs * per_epoch, wanted=wanted,
                    history=history, average=average, kept_model=kept_model,
                    best_state=copy.deepcopy(kept_model.state_dict()))

    def _train_epoch(self, run: _Run) -> None:
        """One pass over the shuffled training sequences: an Adam update per minibatch (with the
        schedule, the average and the snapshots); appends the epoch's terms to the history."""
        tc, history = self.train_config, run.history
        self.model.train()
        permutation = run.train_index[torch.randperm(len(run.train_index), generator=run.shuffle_generator)
                                      .to(self.device)]
        epoch_terms: list[tuple[int, dict[str, float]]] = []
        for batch_index in permutation.split(tc.batch_size):
            batch_obs, batch_actions, batch_mask = _crop(run.obs[batch_index], run.actions[batch_index],
                                                         run.mask[batch_index])
            with torch.autocast(device_type=self.device.type, dtype=torch.bfloat16, enabled=run.use_bf16):
                loss, terms = self.model.loss(batch_obs, batch_actions, batch_mask,
                                              generator=run.noise_generator)
            run.optimiser.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), tc.grad_clip_norm)
            if tc.schedule != "constant":
                for group in run.optimiser.param_groups:
                    group["lr"] = tc.learning_rate * learning_rate_factor(
                        tc.schedule, min(run.n_updates_done, run.n_updates - 1), run.n_updates, tc.warmup_fraction)
            run.optimiser.step()
            if run.average is not None:
                run.average.update_parameters(self.model)
            run.n_updates_done += 1
            if run.n_updates_done in run.wanted:
                self.snapshots[run.n_updates_done] = _cpu_state(self.model)
                if run.average is not None:
                    self.ema_snapshots[run.n_updates_done] = _cpu_state(run.average.module)
            epoch_terms.append((int(batch_mask.sum()), terms))
        history.learning_rates.append(float(run.optimiser.param_groups[0]["lr"]))
        history.train_terms.append(_weighted_mean(epoch_terms))
        history.train_loss.append(-history.train_terms[-1]["elbo"])

    def _validate(self, run: _Run) -> dict[str, float]:
        """The kept model's terms on the validation sequences (the training ones when none are
        held out), appended to the history."""
        monitor = run.val_index if run.history.n_val else run.train_index
        val_terms = self.evaluate(run.obs[monitor], run.actions[monitor], run.mask[monitor], model=run.kept_model)
        run.history.val_terms.append(val_terms)
        run.history.val_loss.append(-val_terms["elbo"])
        return val_terms

    def _keep_if_best(self, run: _Run, val_terms: dict[str, float], epoch: int) -> bool:
        """Whether this epoch beats the best selection score so far; if so its parameters are kept."""
        score = _selection_score(val_terms, self.train_config.select_by)
        if score < run.history.best_val_loss:
            run.history.best_val_loss, run.history.best_epoch = score, epoch
            run.best_state = copy.deepcopy(run.kept_model.state_dict())
            run.epochs_without_gain = 0
            return True
        return False

    def _out_of_patience(self, run: _Run) -> bool:
        """Counts an epoch without gain; True once ``patience`` of them ran in a row."""
        run.epochs_without_gain += 1
        return run.epochs_without_gain >= self.train_config.patience

    def _finish_run(self, run: _Run, start: float) -> TrainHistory:
        """Restores the kept parameters, times the run and stores its history."""
        history = run.history
        self.model.load_state_dict(run.best_state)
        self.model.eval()
        history.wall_time_s = time.perf_counter() - start
        n_epochs = len(history.train_loss)
        history.samples_per_s = n_epochs * len(run.train_index) / max(history.wall_time_s, 1e-9)
        self.history = history
        return history

    @torch.no_grad()
    def evaluate(self, obs: Any, actions: Any, mask: Any, batch_size: int = 256,
                 model: SwitchingSkillModel | None = None) -> dict[str, float]:
        """Each term of the objective per valid step on the given sequences (a fixed noise seed,
        so evaluations of the same parameters are equal). ``elbo`` is the negative loss.
        ``model``: another model of the same config (the parameter average); default ours."""
        model = self.model if model is None else model
        was_training = model.training
        model.eval()
        generator = torch.Generator(device=self.device).manual_seed(int(self.train_config.seed) + 2)
        obs, actions, mask = check_sequences(obs, actions, mask, self.model_config.obs_dim,
                                             self.model_config.act_dim, self.device)
        parts = []
        for index in torch.arange(obs.shape[0], device=self.device).split(batch_size):
            batch = _crop(obs[index], actions[index], mask[index])
            _, terms = model.loss(*batch, generator=generator)
            parts.append((int(batch[2].sum()), terms))
        model.train(was_training)
        return _weighted_mean(parts)

    def policy(self, reset_window_on_switch: bool = True) -> SkillPolicy:
        """A :class:`SkillPolicy` over the trained model (``reset(B)`` then ``act(obs)``)."""
        return SkillPolicy(self.model, reset_window_on_switch=reset_window_on_switch)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write ``path`` (state dict + configs + history, one torch file) and ``path.json``
        (configs + history, readable), both atomically. :meth:`load` reads ``path`` alone."""
        path = Path(path)
        metadata = {
            "format": _FORMAT,
            "model_config": self.model_config.to_dict(),
            "train_config": self.train_config.to_dict(),
            "history": self.history.to_dict(),
        }
        state = {name: tensor.detach().cpu() for name, tensor in self.model.state_dict().items()}
        buffer = io.BytesIO()
        torch.save({"metadata_json": json.dumps(metadata), "state_dict": state}, buffer)
        provenance.atomic_write_bytes(path, buffer.getvalue())
        provenance.atomic_write_json(path.with_name(path.name + ".json"), metadata)
        return path

    @classmethod
    def load(cls, path: str | Path, device: str | None = None) -> "Trainer":
        """The trainer saved at ``path``; parameters bit-identical. ``device`` overrides the saved one.

        A missing, truncated or foreign file raises ``ValueError`` naming ``path`` and what is wrong
        with it (so a caller holding a cache can rebuild it).
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no saved model at {path}")
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile,
                ValueError, KeyError, AttributeError) as error:
            raise ValueError(f"{path}: not a readable model file written by Trainer.save "
                             f"({type(error).__name__}: {error})") from error
        if not isinstance(blob, dict) or "metadata_json" not in blob or "state_dict" not in blob:
            raise ValueError(f"{path} is not a file written by Trainer.save")
        try:
            metadata = json.loads(blob["metadata_json"])
        except (TypeError, ValueError) as error:
            raise ValueError(f"{path}: its metadata is not JSON ({error})") from error
        if not isinstance(metadata, dict) or metadata.get("format") != _FORMAT:
            found = metadata.get("format") if isinstance(metadata, dict) else metadata
            raise ValueError(f"{path} has format {found!r}, expected {_FORMAT!r}")
        try:
            train_values = dict(metadata["train_config"])
            if device is not None:
                train_values["device"] = device
            trainer = cls(ModelConfig.from_dict(metadata["model_config"]), TrainConfig.from_dict(train_values))
            trainer.model.load_state_dict(blob["state_dict"])
            history = TrainHistory(**metadata["history"])
        except (KeyError, TypeError, RuntimeError, ValueError) as error:
            raise ValueError(f"{path}: does not describe a model this package can rebuild "
                             f"({type(error).__name__}: {error})") from error
        trainer.model.eval()
        trainer.history = history
        return trainer


def _cpu_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().cpu().clone() for name, tensor in model.state_dict().items()}


def _check_snapshots(snapshots: Sequence[int]) -> set[int]:
    """The snapshot update counts as a set; ValueError unless each is an int >= 1."""
    if isinstance(snapshots, (str, bytes)) or not isinstance(snapshots, Iterable):
        raise ValueError(f"snapshots must be a sequence of update counts, got {snapshots!r}")
    counts = list(snapshots)
    for count in counts:
        if not validate.is_int(count) or count < 1:
            raise ValueError(f"snapshots must be update counts >= 1, got {count!r} in {counts!r}")
    return {int(count) for count in counts}


def _selection_score(terms: dict[str, float], select_by: str) -> float:
    """The validation number an epoch is kept by (lower is better); see ``TrainConfig.select_by``."""
    if select_by == "action" and "action_mixture" in terms:
        return -terms["action_mixture"]
    return -terms["elbo"]              # "loss"; and bc / mdn, whose whole loss is the action term


def _crop(obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor
          ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Drop trailing steps padded in every sequence of the batch (the model is causal, so the
    valid steps' outputs do not change)."""
    length = int(mask.any(dim=0).nonzero().max()) + 1
    return obs[:, :length], actions[:, :length], mask[:, :length]


def _weighted_mean(parts: list[tuple[int, dict[str, float]]]) -> dict[str, float]:
    total = sum(weight for weight, _ in parts)
    return {name: sum(weight * terms[name] for weight, terms in parts) / total for name in parts[0][1]}
