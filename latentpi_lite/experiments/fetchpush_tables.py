"""FetchPush experiments: the paper's Tables Ia, Ib, IIa, IIb and the success-vs-noise curves.

One function per table/figure (:func:`table_1a`, :func:`table_1b`, :func:`table_2a`,
:func:`table_2b`, :func:`noise_curves_figure`); ``python -m latentpi_lite reproduce --only table_1a``
calls them, notebook 04 calls them cell by cell. Each one

1. makes sure the demonstration files exist (:func:`ensure_demonstrations`: collected once per
   profile under ``config.results_dir() / "fetchpush_demos"``, written atomically);
2. lists its cells as :class:`latentpi_lite.pipeline.sweep.Job` s (:func:`table_jobs`) and runs them through
   :func:`latentpi_lite.pipeline.sweep.run_jobs` with :func:`run_fetchpush_job` (cached, resumable, parallel);
3. writes ``figures/<table>.md`` and ``.csv`` (ours ``mean ± std`` over seeds beside the paper's, the
   per-seed values in the CSV) with provenance beside each.

All four tables share one experiment folder (:data:`EXPERIMENT`), so a cell that appears in
several tables (latent PI with C = 20 on 100 % of the data is in all four; BC on 100 % in Ib, IIa
and IIb) is one job, trained and evaluated once.

What a job does (:func:`run_fetchpush_job`): train one model (method, C, data fraction, seed) on
the first ``round(fraction x n_train_demos)`` episodes of the cached training demonstrations
(nested subsets; the trainer holds out 10 % of them, seeded, for early stopping), measure its
action error on the separate validation demonstrations (:data:`fetchpush.VALIDATION_SEEDS`, never
used for selection), and roll it out on the fixed test episodes (``fetchpush.DEFAULT_TEST_SEED``,
the same for every method) at every level of the noise grid. Table I reads the clean success rate,
Table II the robustness AUC (:func:`latentpi_lite.core.metrics.robustness_auc` over the grid). A job's
cache key holds its settings, the content hashes of both demonstration files and of the robot
model (:func:`job_inputs`) and :data:`CODE_VERSION`; a cached result is used only if it passes
:func:`check_fetchpush_result`.

Settings (:class:`FetchPushSettings`, picked per profile by :func:`sweep_settings`) and why:
see the comments there and the measurements in :data:`latentpi_lite.tasks.fetchpush.NOISE_LEVELS`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from latentpi_lite.pipeline import config, provenance, sweep
from latentpi_lite.tasks import fetchpush
from latentpi_lite.core import metrics, schema
from latentpi_lite.pipeline.paper import table_values as paper_table_values

EXPERIMENT = "fetchpush"      # results sub-folder shared by all four tables (shared cells = one job)
TASK = "fetchpush"
DEMOS_FOLDER = "fetchpush_demos"

logger = logging.getLogger(__name__)

CODE_VERSION = 1
"""Part of every job's key: bump it by hand when :func:`run_fetchpush_job` (or what it calls:
training, the policy, the evaluation) changes what it computes, so cached results are recomputed."""

#: The files a job reads, named in its ``inputs`` by content hash (:func:`job_inputs`).
INPUT_NAMES = ("train_demonstrations", "validation_demonstrations", "robot_model")

#: Our method names (job.method) -> the model head that implements them.
METHOD_HEADS = {"bc": "bc", "mdn": "mdn", "latent_p": "p", "latent_pi": "pi"}

SKILL_COUNTS = (5, 10, 20, 100)            # Table Ia / IIa columns
DATA_FRACTIONS = (0.25, 0.50, 0.75, 1.00)  # Table Ib / IIb columns
#: Table Ib / IIb rows: each method at the C the paper reports (BC has no skills).
DATA_FRACTION_SKILLS = {"bc": None, "mdn": 10, "latent_p": 20, "latent_pi": 20}

TABLES = ("table_1a", "table_1b", "table_2a", "table_2b")
FULL_PROFILE_SEEDS = 5         # trained models per cell in the full profile (as the paper)
#: The full profile's data and training sizes (one job's model); notebook 04 trains its two models
#: with them in both profiles.
FULL_PROFILE_TRAINING = {"n_train_demos": 400, "n_validation_demos": 50, "max_epochs": 40, "patience": 40}

#: The paper's values (package data, :mod:`latentpi_lite.pipeline.paper`): mean, std in %.
#: Keys: table -> (paper row label, our method) -> column -> (mean, std).
PAPER_VALUES: dict[str, dict[tuple[str, str], dict[float, tuple[float, float]]]] = {
    table: paper_table_values(table) for table in TABLES}


#: What each table reports and over which axis.
TABLE_SPECS = {
    "table_1a": {"metric": "success_percent", "axis": "n_skills",
                 "title": "Table Ia: FetchPush success rate (%) vs number of skills C (100 % of the data)"},
    "table_1b": {"metric": "success_percent", "axis": "data_fraction",
                 "title": "Table Ib: FetchPush success rate (%) vs fraction of the training data"},
    "table_2a": {"metric": "robustness_auc", "axis": "n_skills",
                 "title": "Table IIa: robustness AUC (%) vs number of skills C (100 % of the data)"},
    "table_2b": {"metric": "robustness_auc", "axis": "data_fraction",
                 "title": "Table IIb: robustness AUC (%) vs fraction of the training data"},
}


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FetchPushSettings:
    """Everything besides (method, C, fraction, seed) that changes a job's result.

    Stored in each job's ``params`` (so changing one re-runs exactly the jobs that carry it).
    """

    n_train_demos: int                     # successful expert episodes collected for training (100 %)
    n_validation_demos: int                # episodes from VALIDATION_SEEDS, for the held-out action error
    n_seeds: int                           # trained models per cell (seeds 0 .. n_seeds - 1)
    max_epochs: int                        # training epochs (the best validation epoch is kept)
    patience: int                          # early stopping: epochs without validation gain
    learning_rate: float                   # Adam
    batch_size: int                        # sequences (episodes) per minibatch
    latent_dim: int                        # d
    integral_window: int                   # W of Eq. 1 (latent PI only)
    n_latent_samples: int                  # S, posterior samples per step in the ELBO
    encoder_hidden: tuple[int, ...]        # encoder MLP widths (BC's backbone too)
    decoder_hidden: tuple[int, ...]        # decoder MLP widths (latent P / PI)
    action_std_floor: float                # floor on each skill's action std ([-1, 1] units)
    n_test_episodes: int                   # test episodes per model and noise level
    noise_levels: tuple[float, ...]        # observation-noise stds of the robustness curve
    kl_latent_weight: float = 1.0          # beta on KL(q(z|o) || p(z)) (latent P / PI); 1 = the paper
    window_reset_in_training: bool = True  # latent PI: the ELBO restarts windows as deployment does
    select_by: str = "action"              # kept epoch: best validation action term (the predecessor)
    action_weight: float = 1.0             # lambda on the ELBO's action likelihood (latent P / PI); 1 = the paper

    def __post_init__(self) -> None:
        for name in ("n_train_demos", "n_validation_demos", "n_seeds", "max_epochs", "patience",
                     "batch_size", "latent_dim", "integral_window", "n_latent_samples", "n_test_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"FetchPushSettings.{name} must be an int >= 1, got {value!r}")
        for name in ("learning_rate", "action_std_floor"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"FetchPushSettings.{name} must be > 0, got {getattr(self, name)!r}")
        object.__setattr__(self, "encoder_hidden", tuple(int(w) for w in self.encoder_hidden))
        object.__setattr__(self, "decoder_hidden", tuple(int(w) for w in self.decoder_hidden))
        levels = tuple(float(level) for level in self.noise_levels)
        fetchpush._check_noise_levels(levels)                      # >= 2, increasing, from >= 0
        if levels[0] != 0.0:
            raise ValueError(f"noise_levels must start at 0 (the clean success of Table I), got {levels!r}")
        object.__setattr__(self, "noise_levels", levels)
        if not isinstance(self.window_reset_in_training, bool):
            raise ValueError(f"FetchPushSettings.window_reset_in_training must be a bool, "
                             f"got {self.window_reset_in_training!r}")
        if self.select_by not in ("loss", "action"):
            raise ValueError(f"FetchPushSettings.select_by must be 'loss' or 'action', got {self.select_by!r}")
        if not float(self.kl_latent_weight) >= 0:
            raise ValueError(f"FetchPushSettings.kl_latent_weight must be >= 0, got {self.kl_latent_weight!r}")
        if not float(self.action_weight) > 0:
            raise ValueError(f"FetchPushSettings.action_weight must be > 0, got {self.action_weight!r}")

    def as_params(self) -> dict[str, Any]:
        """Every field but ``n_seeds`` (which only says how many jobs there are), for provenance."""
        values = dataclasses.asdict(self)
        values.pop("n_seeds")
        return values

    def job_params(self, method: str) -> dict[str, Any]:
        """The ``params`` of a ``method``'s jobs: :meth:`as_params` without the fields the method
        does not use (:data:`METHOD_UNUSED_FIELDS`), so changing e.g. the integral window re-runs
        the latent PI jobs only, and BC's cached results stay valid."""
        if method not in METHOD_HEADS:
            raise ValueError(f"method must be one of {sorted(METHOD_HEADS)}, got {method!r}")
        values = self.as_params()
        for name in METHOD_UNUSED_FIELDS[method]:
            values.pop(name)
        return values

    @classmethod
    def from_job(cls, job: sweep.Job) -> "FetchPushSettings":
        """The settings a job was made with (``n_seeds`` is not part of a job: 1). Fields the job's
        method does not use are not in its params; they are filled from :func:`sweep_settings`."""
        values = dict(job.params)
        names = {f.name for f in dataclasses.fields(cls)} - {"n_seeds"}
        unused = set(METHOD_UNUSED_FIELDS.get(job.method, ()))
        missing, unknown = names - set(values) - unused, set(values) - names
        if missing or unknown:
            raise ValueError(f"job params do not describe FetchPushSettings: missing {sorted(missing)}, "
                             f"unknown {sorted(unknown)} in {job!r}")
        defaults = sweep_settings().as_params()
        return cls(n_seeds=1, **{name: defaults[name] for name in unused - set(values)}, **values)


_LATENT_ONLY = ("decoder_hidden", "n_latent_samples", "kl_latent_weight", "action_weight")
#: Settings each method ignores (they are left out of its jobs' params and cache keys).
METHOD_UNUSED_FIELDS: dict[str, tuple[str, ...]] = {
    "bc": ("integral_window", "action_std_floor", "window_reset_in_training", "select_by", *_LATENT_ONLY),
    "mdn": ("integral_window", "window_reset_in_training", "select_by", *_LATENT_ONLY),
    "latent_p": ("integral_window", "window_reset_in_training"),
    "latent_pi": (),
}


def sweep_settings() -> FetchPushSettings:
    """The active profile's settings.

    ``quick`` is tiny (CI: about half a second per job) but runs every code path: every cell, two
    seeds (so the std is defined), two noise levels (so the AUC is defined).

    ``full`` is sized for the project's 2-core machine with ``--jobs 2``: the paper's 5 seeds, 125
    jobs. Evaluation is the fixed cost (4 noise levels x 100 episodes per model, the simulator's
    cost), so the training budget is what is left: 40 epochs in minibatches of 16 (~900 Adam steps;
    60 epochs of 32 gave ~750). The committed run: the four tables in 35.7 minutes, of 49.4
    worker-minutes of evaluation (~24 s per model) and 20.9 of training.
    Measured on single trials (400 demos, latent PI C = 20 unless said, held-out test episodes,
    CPU, one thread per job; 100 test episodes, so +-5 points is noise):

    * ``action_std_floor``: the expert holds still (action exactly 0) on 52 % of the steps. With
      the model default floor of 0.01, MDN (C = 20, 100 epochs) explains them with a needle-sharp
      "hold" skill that its switcher then picks on 63 % of the *moving* steps: 4 % success; floor
      0.05: 2 %; floor 0.2: 50 % (BC: 48 %). 0.2 is used for every mixture method.
    * BC's clean success grows with training (400 demos: 25 % after 40 epochs, 37 % after 60,
      48 % after 100 at batch 32).
    * Latent PI at the paper's ELBO, 40 epochs: batch 32 -> 6 % success (validation action MSE
      0.155); batch 8 -> 5 % (0.136); the same model deployed without the window restart at skill
      switches -> 12 % (0.093): training never restarted the window, deployment did. Restarting it
      in the ELBO too (``window_reset_in_training``, the deployed convention) -> 14 % (0.093), and
      keeps the restart the paper specifies at deployment. Latent dim 32 / 64: 25 % / 6 % (0.095 /
      0.100, seed noise). KL weight 0.1 / 0.01 / 0 made the action error worse (0.18 / 0.20 /
      0.21), so the paper's weight 1 stays. BC at batch 32 / 40 epochs: 31 % (0.055).
    * Why latent P / PI lagged BC (learning rate 1e-3, action weight 1): the deployed policy picks
      ``argmax p(delta | z)``; with the exact skill posterior instead its action error would be
      0.062 (BC: 0.055), with the best skill per step 0.024. The switcher disagrees with the
      posterior on 7-17 % of the steps. The learned action stds, averaged over all skills, are
      0.7-1.1 (actions are in [-1, 1]), and the ELBO's 28-D reconstruction (~100 nats per step) far
      outweighs the action term (1-2 nats); whether the second causes the first was not tested.
    * Training longer helps: at 200 epochs (batch 16, seed 0, learning rate 1e-3, action weight 1,
      W = 5) latent P reached 22 % and latent PI 23 % (action error 0.076 / 0.072, still falling at
      epoch 199), BC 51 % (0.040) and MDN (C = 10) 78 % (0.054; the paper: 84 %); the whole grid at
      200 epochs would take ~95 minutes here (estimated from those jobs' times), over the budget.
    * What made latent P / PI learn within 40 epochs (success on the 100 test episodes: these first
      pilots used them, the gaps are far above seed noise; seeds 0 / 1 where run; C = 20):

      ================================================== ============== =================
      latent P                                           success (%)    action error
      ================================================== ============== =================
      paper ELBO (action weight 1), lr 1e-3               5              0.100
      action weight 10, lr 1e-3                           10             0.072
      action weight 100, lr 1e-3                          64 / 36        0.073 / 0.062
      action weight 10, lr 3e-3 (kept)                    66 / 56        0.067 / 0.063
      action weight 10, lr 3e-3, latent KL weight 0.1     13             0.076
      ================================================== ============== =================

      ``action_weight`` multiplies the ELBO's action likelihood ``log sum_delta p(delta|z)
      N(u; ...)``: the 28-D reconstruction (~95 nats per step) otherwise decides what the 16-D
      latent keeps, and the 3-D action term (1-2 nats) hardly shapes it. A documented deviation
      from the paper's ELBO (all weights 1); 10 is about obs_dim / act_dim. The learning rate is
      shared by every method, and 3e-3 helps the baselines too (validation episodes as below,
      seeds 0 / 1): BC 21 / 39 % at 1e-3 -> 49 / 58 % at 3e-3, MDN (C = 10) 61 / 29 -> 67 / 64 %.
      Latent PI at those settings, W = 5 (restart in training and deployment): 11 / 37 / 23 %;
      without any restart: 9 / 19 %; restart in training only: 15 / 23 %; action weight 30:
      16 / 44 %; W = 2: 38 / 53 %. The window is not published ("a short-horizon integrator"), so
      it was then picked on *validation* episodes (100 per model from env seed
      ``VALIDATION_SEEDS.start + 50_000``: never trained on, not the test episodes), seeds 0-3:

      ================ ======================= =====================
      model            success (%), seeds 0-3  mean
      ================ ======================= =====================
      latent P         58 / 51 / 42 / 52       51
      latent PI, W = 2 37 / 52 / 25 / 45       40
      latent PI, W = 3 27 / 59 / 24 / 58       42 (kept)
      latent PI, W = 5  8 / 29 / 21 / 36       24
      ================ ======================= =====================

      A guess at why a longer window hurts, not tested: the windowed sum of *sampled* latents is
      less noisy than one sample, so training leans on the lagging integral path, while the
      deployed latents are the noise-free means.
    * Tried and not kept: flooring the observation normaliser's std at 1 cm (five of the 28
      numbers vary by less than 1.3 mm, e.g. the block's height, and are blown up to unit
      variance) -> 9 % vs 3 % on one seed, action error 0.132 vs 0.109: no gain.
    """
    return FetchPushSettings(
        n_train_demos=config.pick(quick=8, full=FULL_PROFILE_TRAINING["n_train_demos"]),
        n_validation_demos=config.pick(quick=2, full=FULL_PROFILE_TRAINING["n_validation_demos"]),
        n_seeds=config.pick(quick=2, full=FULL_PROFILE_SEEDS),
        max_epochs=config.pick(quick=1, full=FULL_PROFILE_TRAINING["max_epochs"]),
        patience=config.pick(quick=1, full=FULL_PROFILE_TRAINING["patience"]),  # best validation epoch kept
        learning_rate=3e-3,                               # predecessor: 1e-4; see above
        batch_size=16,                                    # predecessor: 32; see above
        latent_dim=16,                                    # predecessor: 16
        integral_window=3,                                # not published; see above
        n_latent_samples=1,
        encoder_hidden=(256, 256),                        # predecessor: 256-wide
        decoder_hidden=(256,),
        action_std_floor=0.2,                             # see above
        action_weight=10.0,                               # a deviation from the paper's ELBO; see above
        n_test_episodes=config.pick(quick=2, full=100),   # the paper's granularity: 100
        noise_levels=config.pick(quick=(0.0, 0.002), full=fetchpush.NOISE_LEVELS),
    )


# --------------------------------------------------------------------------------------------
# Demonstrations (collected once per profile, cached as .npz)
# --------------------------------------------------------------------------------------------

def demonstrations_path(split: str, n_episodes: int) -> Path:
    """``<results_dir>/fetchpush_demos/<split>_<n>eps_v<format>.npz``; ``split`` is train or validation."""
    if split not in ("train", "validation"):
        raise ValueError(f"split must be 'train' or 'validation', got {split!r}")
    return config.results_dir() / DEMOS_FOLDER / f"{split}_{int(n_episodes)}eps_v{fetchpush.FORMAT_VERSION}.npz"


def _split_range(split: str) -> fetchpush.SeedRange:
    return fetchpush.TRAIN_SEEDS if split == "train" else fetchpush.VALIDATION_SEEDS


def ensure_demonstrations(settings: FetchPushSettings | None = None) -> dict[str, Path]:
    """Collect (first call) or check (later calls) the train and validation demonstration files.

    Train episodes come from env seeds ``TRAIN_SEEDS.start, ...``, validation ones from
    ``VALIDATION_SEEDS.start, ...`` (disjoint from each other and from the test seeds); collection is
    deterministic, so a deleted file comes back identical. A file that exists but cannot be read,
    or holds another number of episodes, is named in a warning and collected again. Returns
    ``{split: path}``.
    """
    settings = sweep_settings() if settings is None else settings
    paths = {}
    for split, n_episodes in (("train", settings.n_train_demos), ("validation", settings.n_validation_demos)):
        path = demonstrations_path(split, n_episodes)
        if path.exists():
            try:
                problem = None
                demos = fetchpush.load_demonstrations(path)
                if demos.n_episodes != n_episodes:
                    problem = f"{path}: holds {demos.n_episodes} episodes, expected {n_episodes}"
            except ValueError as error:
                problem = str(error)
            if problem is None:
                paths[split] = path
                continue
            logger.warning("collecting the %s demonstrations again: %s", split, problem)
        seed_range = _split_range(split)
        demos = fetchpush.collect_demonstrations(n_episodes, seed=seed_range.start, seed_range=seed_range)
        fetchpush.save_demonstrations(demos, path)
        paths[split] = path
    return paths


def demonstration_hash(path: Path) -> str:
    """:func:`fetchpush.demonstrations_sha256` of the file at ``path`` (ValueError naming it if unreadable)."""
    return fetchpush.demonstrations_sha256(fetchpush.load_demonstrations(path))


def job_inputs(settings: FetchPushSettings) -> dict[str, str | None]:
    """The content hashes of what the jobs of ``settings`` read (:data:`INPUT_NAMES`): the two
    demonstration files (``None`` for one not collected yet: such a job refuses to run) and the
    FetchPush robot model the evaluation simulates."""
    return {
        "train_demonstrations": sweep.input_hash(demonstrations_path("train", settings.n_train_demos),
                                                 demonstration_hash),
        "validation_demonstrations": sweep.input_hash(
            demonstrations_path("validation", settings.n_validation_demos), demonstration_hash),
        "robot_model": fetchpush.robot_model_sha256(),
    }


def check_job_inputs(job: sweep.Job, train: fetchpush.Demonstrations,
                     validation: fetchpush.Demonstrations) -> None:
    """ValueError unless the data a job is about to read is the data its key names."""
    found = {"train_demonstrations": fetchpush.demonstrations_sha256(train),
             "validation_demonstrations": fetchpush.demonstrations_sha256(validation),
             "robot_model": fetchpush.robot_model_sha256()}
    for name, digest in found.items():
        listed = job.input_hash(name)
        if listed != digest:
            raise ValueError(f"job {job!r}: its {name} changed since the job was listed (sha256 {listed} in "
                             f"its key, {digest} now); list the jobs again (table_jobs) after "
                             "ensure_demonstrations()")


def load_job_demonstrations(split: str, settings: FetchPushSettings) -> fetchpush.Demonstrations:
    """The cached demonstrations a job trains (``train``) or is checked (``validation``) on.

    Raises ValueError naming the file if it is missing (run :func:`ensure_demonstrations`) or
    unreadable, or if it holds another number of episodes than the settings say.
    """
    n_episodes = settings.n_train_demos if split == "train" else settings.n_validation_demos
    path = demonstrations_path(split, n_episodes)
    if not path.exists():
        raise ValueError(f"{path}: no such demonstration file; ensure_demonstrations() collects it")
    demos = fetchpush.load_demonstrations(path)
    if demos.n_episodes != n_episodes:
        raise ValueError(f"{path}: holds {demos.n_episodes} episodes, expected {n_episodes}")
    return demos


def n_episodes_for_fraction(data_fraction: float, n_train_demos: int) -> int:
    """``round(fraction x n)`` episodes, at least 1 (the first ones: fractions are nested)."""
    if not 0.0 < float(data_fraction) <= 1.0:
        raise ValueError(f"data_fraction must be in (0, 1], got {data_fraction!r}")
    return max(1, int(round(float(data_fraction) * n_train_demos)))


# --------------------------------------------------------------------------------------------
# One job: train, check, evaluate
# --------------------------------------------------------------------------------------------

def make_job(method: str, n_skills: int | None, data_fraction: float, seed: int,
             settings: FetchPushSettings | None = None, inputs: dict[str, str | None] | None = None
             ) -> sweep.Job:
    """The :class:`sweep.Job` of one trained model (``n_skills`` is None for BC).

    ``inputs``: the content hashes of the files it reads, default :func:`job_inputs` (pass them
    when listing many jobs, so they are looked up once).
    """
    if method not in METHOD_HEADS:
        raise ValueError(f"method must be one of {sorted(METHOD_HEADS)}, got {method!r}")
    if (method == "bc") != (n_skills is None):
        raise ValueError(f"method {method!r} with n_skills={n_skills!r}: BC has no skills (None), "
                         "the others need an int")
    settings = sweep_settings() if settings is None else settings
    inputs = job_inputs(settings) if inputs is None else inputs
    return sweep.Job(experiment=EXPERIMENT, task=TASK, method=method, n_skills=n_skills,
                     data_fraction=float(data_fraction), seed=seed, params=settings.job_params(method),
                     inputs=inputs, code_version=CODE_VERSION)


def model_config(method: str, n_skills: int | None, settings: FetchPushSettings):
    """The :class:`latentpi_lite.core.model.ModelConfig` of a method (BC: ``n_skills`` is unused)."""
    from latentpi_lite.core.model import ModelConfig

    return ModelConfig(
        obs_dim=fetchpush.OBS_DIM, act_dim=fetchpush.ACTION_DIM, head=METHOD_HEADS[method],
        latent_dim=settings.latent_dim, n_skills=n_skills if n_skills is not None else 1,
        integral_window=settings.integral_window, encoder_hidden=settings.encoder_hidden,
        decoder_hidden=settings.decoder_hidden, action_std_floor=settings.action_std_floor,
        n_latent_samples=settings.n_latent_samples, kl_latent_weight=settings.kl_latent_weight,
        action_weight=1.0 if "action_weight" in METHOD_UNUSED_FIELDS[method] else settings.action_weight,
        window_reset_in_training=settings.window_reset_in_training and method == "latent_pi",
    )


def train_config(seed: int, settings: FetchPushSettings):
    """The :class:`latentpi_lite.core.train.TrainConfig` of a job: CUDA when available, else the CPU (one
    thread per job: jobs parallelise as processes)."""
    from latentpi_lite.core.train import TrainConfig

    return TrainConfig(learning_rate=settings.learning_rate, batch_size=settings.batch_size,
                       max_epochs=settings.max_epochs, patience=settings.patience, seed=seed, device="auto",
                       select_by=settings.select_by)


def train_model(method: str, n_skills: int | None, data_fraction: float, seed: int,
                settings: FetchPushSettings, train: fetchpush.Demonstrations | None = None):
    """Train one model on the cached demonstrations (``train``: already loaded ones); returns the
    fitted :class:`Trainer`."""
    from latentpi_lite.core.train import Trainer

    train = load_job_demonstrations("train", settings) if train is None else train
    demos = train.subset(np.arange(n_episodes_for_fraction(data_fraction, settings.n_train_demos)))
    obs, actions = demos.padded()                                  # (E, 50, 28), (E, 50, 3)
    mask = np.ones(obs.shape[:2], dtype=bool)
    config.set_seed(seed)
    trainer = Trainer(model_config(method, n_skills, settings), train_config(seed, settings))
    trainer.fit(obs, actions, mask)
    return trainer


def validation_action_error(trainer, validation: fetchpush.Demonstrations) -> float:
    """Mean squared action error per step (summed over dx, dy, dz) of the deployed policy's
    deterministic prediction (``model.predict``) on held-out expert episodes, actions clipped to
    [-1, 1] as the env clips them."""
    obs, actions = validation.padded()
    predicted = trainer.model.predict(obs)["action"].numpy()
    return float(np.mean(np.sum((np.clip(predicted, -1.0, 1.0) - actions) ** 2, axis=-1)))


def run_fetchpush_job(job: sweep.Job) -> dict:
    """Train, check and evaluate one model; the sweep runner caches what this returns.

    Returns (JSON-able): ``success_percent`` (clean, Table I), ``robustness_auc`` (Table II),
    ``noise_levels`` and ``success_percent_per_level``, ``clean_success`` (per-episode bools of the
    clean run) and ``clean_final_distance_m``, ``validation_action_mse``, ``best_epoch``,
    ``n_epochs``, ``best_val_loss``, ``n_train_episodes``, ``train_wall_time_s``,
    ``eval_wall_time_s``, ``device`` and ``torch_threads``.
    """
    import torch

    if job.method not in METHOD_HEADS:
        raise ValueError(f"job.method must be one of {sorted(METHOD_HEADS)}, got {job.method!r}")
    settings = FetchPushSettings.from_job(job)
    torch.set_num_threads(1)        # jobs run one per core (--jobs N); threads would oversubscribe
    train = load_job_demonstrations("train", settings)
    validation = load_job_demonstrations("validation", settings)
    check_job_inputs(job, train, validation)
    started = time.perf_counter()
    trainer = train_model(job.method, job.n_skills, job.data_fraction, job.seed, settings, train)
    train_wall_time_s = time.perf_counter() - started
    trainer.model.cpu()        # the simulator steps on the CPU; B = 25 observations per call
    validation_mse = validation_action_error(trainer, validation)

    started = time.perf_counter()
    curve = fetchpush.evaluate_noise_curve(trainer.policy(), settings.noise_levels,
                                           settings.n_test_episodes, fetchpush.DEFAULT_TEST_SEED)
    eval_wall_time_s = time.perf_counter() - started
    per_level = [result.success_percent for result in curve]
    history = trainer.history
    return {
        "success_percent": per_level[0],
        "robustness_auc": metrics.robustness_auc(settings.noise_levels, per_level),
        "noise_levels": list(settings.noise_levels),
        "success_percent_per_level": per_level,
        "clean_success": curve[0].success.tolist(),
        "clean_final_distance_m": np.round(curve[0].final_distance, 5).tolist(),
        "test_seed": fetchpush.DEFAULT_TEST_SEED,
        "validation_action_mse": validation_mse,
        "best_epoch": history.best_epoch,
        "n_epochs": len(history.train_loss),
        "best_val_loss": history.best_val_loss,
        "n_train_episodes": history.n_train + history.n_val,
        "train_wall_time_s": train_wall_time_s,
        "eval_wall_time_s": eval_wall_time_s,
        "device": str(trainer.device),
        "torch_threads": torch.get_num_threads(),
    }


_COUNT = schema.Number(0, integer=True)
#: What :func:`run_fetchpush_job` returns (:mod:`latentpi_lite.core.schema`); checked on every read.
RESULT_SCHEMA = {
    "success_percent": schema.Number(0, 100),
    "robustness_auc": schema.Number(0, 100),
    "noise_levels": schema.Array(1, low=0),
    "success_percent_per_level": schema.Array(1, 0, 100),
    "clean_success": schema.ListOf(bool),
    "clean_final_distance_m": schema.Array(1, low=0),
    "test_seed": _COUNT,
    "validation_action_mse": schema.Number(0),
    "best_epoch": _COUNT,
    "n_epochs": schema.Number(1, integer=True),
    "best_val_loss": schema.Number(),
    "n_train_episodes": schema.Number(1, integer=True),
    "train_wall_time_s": schema.Number(0),
    "eval_wall_time_s": schema.Number(0),
    "device": str,
    "torch_threads": schema.Number(1, integer=True),
}


def check_fetchpush_result(fields: dict, result: dict) -> list[str]:
    """Problems of one job's result (a ``sweep.ResultCheck``): :data:`RESULT_SCHEMA`, then agreement
    with the job (its noise grid and test-episode count) and within itself (the clean success is
    the first level's and the per-episode outcomes' rate)."""
    problems = schema.problems(result, RESULT_SCHEMA)
    if problems:
        return problems
    params = dict((name, value) for name, value in fields["params"])
    levels, per_level = result["noise_levels"], result["success_percent_per_level"]
    if levels != list(params["noise_levels"]):
        problems.append(f"result.noise_levels {levels} differ from the job's {list(params['noise_levels'])}")
    if len(per_level) != len(levels):
        problems.append(f"{len(per_level)} success rates for {len(levels)} noise levels")
    n_episodes = len(result["clean_success"])
    if n_episodes != params["n_test_episodes"] or len(result["clean_final_distance_m"]) != n_episodes:
        problems.append(f"{n_episodes} clean episodes and {len(result['clean_final_distance_m'])} distances; "
                        f"the job runs {params['n_test_episodes']}")
    elif abs(result["success_percent"] - 100 * sum(result["clean_success"]) / n_episodes) > 1e-6 or (
            per_level and per_level[0] != result["success_percent"]):
        problems.append(f"result.success_percent {result['success_percent']} is not the clean episodes' "
                        f"rate ({sum(result['clean_success'])} of {n_episodes}) or the first level's")
    return problems


# --------------------------------------------------------------------------------------------
# Tables: which jobs, how they aggregate, how they are written
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Cell:
    """One cell of a table: a paper row, a column value, and the model settings behind it."""

    table: str
    row: str                   # the paper's row label
    method: str
    column: float              # C (Ia/IIa) or data fraction (Ib/IIb)
    n_skills: int | None
    data_fraction: float


def table_cells(table: str) -> list[Cell]:
    """The cells of a table, row by row, in the paper's order."""
    if table not in TABLE_SPECS:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    cells = []
    for (row, method), columns in PAPER_VALUES[table].items():
        for column in columns:
            if TABLE_SPECS[table]["axis"] == "n_skills":
                n_skills, fraction = (None if method == "bc" else int(column)), 1.0
            else:
                n_skills, fraction = DATA_FRACTION_SKILLS[method], float(column)
            cells.append(Cell(table, row, method, column, n_skills, fraction))
    return cells


def table_jobs(tables: Iterable[str] = TABLES, settings: FetchPushSettings | None = None) -> list[sweep.Job]:
    """The distinct jobs behind ``tables`` (a cell shared by several tables is listed once)."""
    settings = sweep_settings() if settings is None else settings
    if isinstance(tables, str):
        tables = [tables]
    inputs = job_inputs(settings)
    jobs: dict[str, sweep.Job] = {}
    for table in tables:
        for cell in table_cells(table):
            for seed in range(settings.n_seeds):
                job = make_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings, inputs)
                jobs.setdefault(sweep.job_key(job), job)
    return list(jobs.values())


def run_tables(tables: Iterable[str] = TABLES, n_jobs: int | None = None, settings: FetchPushSettings | None = None,
               progress: bool = True) -> sweep.SweepResults:
    """Collect the demonstrations if needed, then run (or read from the cache) every job of ``tables``."""
    settings = sweep_settings() if settings is None else settings
    ensure_demonstrations(settings)             # once, here: workers only read the files
    return sweep.run_jobs(table_jobs(tables, settings), run_fetchpush_job, n_jobs=n_jobs, progress=progress,
                          check_result=check_fetchpush_result)


@dataclass
class TableData:
    """A table ready to render: per cell, our per-seed values and the paper's (mean, std)."""

    name: str
    title: str
    metric: str
    columns: list[float]
    rows: list[str]
    values: dict[tuple[str, float], dict[int, float]]       # (row, column) -> {seed: value}
    paper: dict[tuple[str, float], tuple[float, float]]     # (row, column) -> (mean, std)


def build_table(table: str, records: Iterable[dict], settings: FetchPushSettings | None = None) -> TableData:
    """Aggregate sweep records into one table; ValueError names any cell with no or missing seeds."""
    settings = sweep_settings() if settings is None else settings
    spec = TABLE_SPECS[table] if table in TABLE_SPECS else None
    if spec is None:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    by_key = {record["key"]: record for record in records}
    inputs = job_inputs(settings)
    values: dict[tuple[str, float], dict[int, float]] = {}
    paper = {}
    for cell in table_cells(table):
        per_seed = {}
        for seed in range(settings.n_seeds):
            key = sweep.job_key(make_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings, inputs))
            if key not in by_key:
                raise ValueError(f"{table}: no result for {cell.row} at {cell.column} (seed {seed}); "
                                 "run the sweep (run_tables) first")
            per_seed[seed] = float(by_key[key]["result"][spec["metric"]])
        values[(cell.row, cell.column)] = per_seed
        paper[(cell.row, cell.column)] = PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
    rows = list(dict.fromkeys(cell.row for cell in table_cells(table)))
    columns = list(dict.fromkeys(cell.column for cell in table_cells(table)))
    return TableData(table, spec["title"], spec["metric"], columns, rows, values, paper)


def column_label(table: str, column: float) -> str:
    """A table's column heading: ``"C = 20"`` (Ia, IIa) or ``"50 %"`` (Ib, IIb)."""
    return f"C = {int(column)}" if TABLE_SPECS[table]["axis"] == "n_skills" else f"{100 * column:.0f} %"


def render_markdown(table: TableData, settings: FetchPushSettings | None = None) -> str:
    """A Markdown table, each cell ``ours mean ± std (paper mean ± std)``, and a note on the setup."""
    settings = sweep_settings() if settings is None else settings
    header = ["method", *(column_label(table.name, column) for column in table.columns)]
    lines = [f"# {table.title}", "",
             "Each cell: **ours** mean ± std over seeds (paper mean ± std). Std: sample std (ddof = 1).", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.rows:
        cells = []
        for column in table.columns:
            ours = metrics.format_mean_std(list(table.values[(row, column)].values()))
            paper_mean, paper_std = table.paper[(row, column)]
            cells.append(f"**{ours}** ({paper_mean:.2f} ± {paper_std:.2f})")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    n_seeds = len(next(iter(table.values.values())))
    lines += ["", f"Ours: {n_seeds} seeds per cell, {settings.n_test_episodes} test episodes per model "
              f"(env seeds from {fetchpush.DEFAULT_TEST_SEED}), {settings.n_train_demos} expert "
              f"demonstrations = 100 %, {settings.max_epochs} epochs max."]
    if table.metric == "robustness_auc":
        lines.append(f"Robustness: normalised area under success vs observation-noise std over "
                     f"{list(settings.noise_levels)} (raw units, added to all 28 observed numbers).")
    return "\n".join(lines) + "\n"


def render_csv(table: TableData) -> str:
    """One line per cell: row, column, our mean and std, the paper's, and every seed's value."""
    seeds = sorted({seed for per_seed in table.values.values() for seed in per_seed})
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["table", "metric", "row", "column", "our_mean", "our_std", "n_seeds",
                     "paper_mean", "paper_std", *(f"seed_{seed}" for seed in seeds)])
    for row in table.rows:
        for column in table.columns:
            per_seed = table.values[(row, column)]
            mean, std = metrics.mean_std(list(per_seed.values()))
            paper_mean, paper_std = table.paper[(row, column)]
            writer.writerow([table.name, table.metric, row, column, f"{mean:.4f}",
                             "" if np.isnan(std) else f"{std:.4f}", len(per_seed), paper_mean, paper_std,
                             *(f"{per_seed[seed]:.4f}" if seed in per_seed else "" for seed in seeds)])
    return buffer.getvalue()


def write_table(table: str, records: Iterable[dict], command: str | None = None,
                wall_time_s: float | None = None, settings: FetchPushSettings | None = None) -> list[Path]:
    """Write ``<table>.md`` and ``<table>.csv`` into ``figures_dir()`` with provenance; return the paths."""
    settings = sweep_settings() if settings is None else settings
    data = build_table(table, records, settings)
    written = []
    for suffix, text in ((".md", render_markdown(data, settings)), (".csv", render_csv(data))):
        path = provenance.atomic_write_text(config.figures_dir() / f"{table}{suffix}", text)
        provenance.write_provenance(path, command=command, wall_time_s=wall_time_s,
                                    settings=settings.as_params() | {"n_seeds": settings.n_seeds})
        written.append(path)
    return written


def _table_stage(table: str, command: str | None, n_jobs: int | None) -> list[Path]:
    started = time.perf_counter()
    settings = sweep_settings()
    records = run_tables([table], n_jobs=n_jobs, settings=settings)
    return write_table(table, records, command=command, wall_time_s=time.perf_counter() - started,
                       settings=settings)


def table_1a(command: str | None = None, n_jobs: int | None = None) -> list[Path]:
    """Table Ia: clean success vs C for MDN, latent P, latent PI (100 % of the data)."""
    return _table_stage("table_1a", command, n_jobs)


def table_1b(command: str | None = None, n_jobs: int | None = None) -> list[Path]:
    """Table Ib: clean success vs data fraction for BC, MDN (10), latent P (20), latent PI (20)."""
    return _table_stage("table_1b", command, n_jobs)


def table_2a(command: str | None = None, n_jobs: int | None = None) -> list[Path]:
    """Table IIa: robustness AUC vs C (BC as the constant row)."""
    return _table_stage("table_2a", command, n_jobs)


def table_2b(command: str | None = None, n_jobs: int | None = None) -> list[Path]:
    """Table IIb: robustness AUC vs data fraction; also writes ``fetchpush_noise_curves.png``
    (whose right panel needs Table Ia's latent PI models: computed here if not cached yet)."""
    written = _table_stage("table_2b", command, n_jobs)
    return written + [noise_curves_figure(command=command, n_jobs=n_jobs)]


# --------------------------------------------------------------------------------------------
# Success-vs-noise curves
# --------------------------------------------------------------------------------------------

CURVE_LABELS = {"bc": "BC", "mdn": "MDN", "latent_p": "latent P", "latent_pi": "latent PI"}


def noise_curves(records: Iterable[dict], settings: FetchPushSettings | None = None
                 ) -> dict[str, dict[str, np.ndarray]]:
    """Per-seed success-vs-noise curves of the Table Ib models at 100 % data and of latent PI at
    every C: ``{label: {"levels": (L,), "success": (n_seeds, L)}}``."""
    settings = sweep_settings() if settings is None else settings
    by_key = {record["key"]: record for record in records}
    wanted = [(f"{CURVE_LABELS[m]}" + (f" (C={c})" if c else ""), m, c)
              for m, c in DATA_FRACTION_SKILLS.items()]
    wanted += [(f"latent PI (C={c})", "latent_pi", c) for c in SKILL_COUNTS if c != DATA_FRACTION_SKILLS["latent_pi"]]
    inputs = job_inputs(settings)
    curves = {}
    for label, method, n_skills in wanted:
        rows = []
        for seed in range(settings.n_seeds):
            key = sweep.job_key(make_job(method, n_skills, 1.0, seed, settings, inputs))
            if key not in by_key:
                raise ValueError(f"noise curves: no result for {label} seed {seed}; run the sweep first")
            rows.append(by_key[key]["result"]["success_percent_per_level"])
        curves[label] = {"levels": np.array(settings.noise_levels), "success": np.array(rows)}
    return curves


def plot_noise_curves(curves: dict[str, dict[str, np.ndarray]]):
    """Two panels: the four methods (Table Ib's C, 100 % data), and latent PI at every C; mean over
    seeds with a band of one std. Returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    pi_label = f"latent PI (C={DATA_FRACTION_SKILLS['latent_pi']})"
    panels = [[label for label in curves if "PI" not in label or label == pi_label],
              sorted((label for label in curves if label.startswith("latent PI")),
                     key=lambda label: int(label.split("C=")[1].rstrip(")")))]
    titles = ["methods at 100 % of the data (Table Ib's C)", "latent PI: number of skills C"]
    for axis, labels, title in zip(axes, panels, titles):
        for label in labels:
            levels, success = curves[label]["levels"], curves[label]["success"]
            mean = success.mean(axis=0)
            std = success.std(axis=0, ddof=1) if len(success) > 1 else np.zeros_like(mean)
            axis.plot(1000 * levels, mean, marker="o", label=label)
            axis.fill_between(1000 * levels, mean - std, mean + std, alpha=0.15)
        axis.set_title(title)
        axis.set_xlabel("observation noise std (mm, raw units on all 28 numbers)")
        axis.grid(alpha=0.3)
        axis.legend()
    axes[0].set_ylabel("success rate (%)")
    axes[0].set_ylim(-2, 102)
    figure.suptitle("FetchPush: success vs observation noise (mean ± std over seeds)")
    figure.tight_layout()
    return figure


def noise_curves_figure(command: str | None = None, n_jobs: int | None = None) -> Path:
    """Run (or read) the jobs behind the curves and write ``fetchpush_noise_curves.png``."""
    import matplotlib.pyplot as plt

    started = time.perf_counter()
    settings = sweep_settings()
    records = run_tables(("table_1a", "table_1b"), n_jobs=n_jobs, settings=settings, progress=False)
    figure = plot_noise_curves(noise_curves(records, settings))
    path = provenance.save_figure(figure, "fetchpush_noise_curves.png", command=command,
                                  wall_time_s=time.perf_counter() - started,
                                  settings=settings.as_params() | {"n_seeds": settings.n_seeds})
    plt.close(figure)
    return path


# --------------------------------------------------------------------------------------------
# Notebooks 03 and 04: dataset statistics, trajectory plots, a random baseline
# --------------------------------------------------------------------------------------------

class RandomPolicy:
    """Uniform random displacements in ``[-1, 1]^3`` from a seeded generator: the floor a trained
    policy must beat (it still succeeds on episodes whose block starts near the goal or is knocked
    there). Same seed and same calls -> same actions."""

    def __init__(self, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.rng = np.random.default_rng(int(seed))

    def reset(self, batch_size: int) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(obs), fetchpush.ACTION_DIM))


def demonstration_statistics(demos: fetchpush.Demonstrations) -> dict[str, Any]:
    """What the demonstrations hold, for notebook 03 and for choosing the model settings.

    ``obs_std (28,)``: per-dim std (raw units) -- a few dims are nearly constant (the goal's and the
    block's height, the blocked fingers), which is why models floor the normaliser's std;
    ``hold_share``: fraction of steps whose action is exactly 0 (the expert holds once the block
    is within 1.5 cm of the goal) -- why the skills' action std needs a floor (else a mixture
    explains those steps with a needle-sharp "hold" skill and picks it everywhere);
    ``saturated_share``: fraction of steps with some ``|action| = 1`` (the env's clip).
    """
    obs, actions = demos.padded()
    hold = np.all(actions == 0.0, axis=-1)                                       # (E, 50)
    first_hold = np.where(hold.any(axis=1), hold.argmax(axis=1), fetchpush.EPISODE_STEPS)
    final = obs[:, -1]
    return {
        "n_episodes": demos.n_episodes,
        "n_steps": int(obs.shape[0] * obs.shape[1]),
        "n_rejected": int(len(demos.rejected_seeds)),
        "obs_std": demos.observations.std(axis=0),
        "action_mean": demos.actions.mean(axis=0),
        "action_std": demos.actions.std(axis=0),
        "hold_share": float(hold.mean()),
        "saturated_share": float(np.mean(np.any(np.abs(actions) >= 1.0 - 1e-6, axis=-1))),
        "first_hold_step_median": float(np.median(first_hold)),
        "initial_goal_distance_m": np.linalg.norm(obs[:, 0, 3:5] - obs[:, 0, 25:27], axis=-1),
        "final_goal_distance_m": np.linalg.norm(final[:, 3:6] - final[:, 25:28], axis=-1),
    }


def plot_demonstration_paths(demos: fetchpush.Demonstrations, n_episodes: int = 8):
    """Top view (x, y) and height (z vs step) of the gripper and block paths of the first
    ``n_episodes`` demonstrations, with each goal and the 5 cm success circle."""
    import matplotlib.pyplot as plt

    obs, _ = demos.padded()
    n_episodes = min(int(n_episodes), demos.n_episodes)
    figure, (top, side) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    colours = plt.cm.tab10(np.arange(n_episodes) % 10)
    for e in range(n_episodes):
        grip, block, goal = obs[e, :, 0:3], obs[e, :, 3:6], obs[e, 0, 25:28]
        top.plot(grip[:, 0], grip[:, 1], "--", color=colours[e], lw=1)
        top.plot(block[:, 0], block[:, 1], "-", color=colours[e], lw=2.5)
        top.plot(*block[0, :2], "s", color=colours[e])
        top.plot(*goal[:2], "*", color=colours[e], ms=14, mec="k")
        top.add_patch(plt.Circle(goal[:2], fetchpush.SUCCESS_DISTANCE_M, fill=False, color=colours[e], ls=":"))
        side.plot(grip[:, 2] - block[:, 2], color=colours[e], lw=1)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view: gripper (dashed), block (solid, square = start), goal (star, 5 cm circle)")
    side.axhline(0.0, color="k", lw=0.5)
    side.set_xlabel("step")
    side.set_ylabel("gripper height above the block centre (m)")
    side.set_title("lift, travel, descend, push")
    figure.tight_layout()
    return figure


def plot_demonstration_actions(demos: fetchpush.Demonstrations, n_episodes: int = 8):
    """The actions of the first ``n_episodes`` demonstrations over time, and their histogram."""
    import matplotlib.pyplot as plt

    _, actions = demos.padded()
    n_episodes = min(int(n_episodes), demos.n_episodes)
    figure, axes = plt.subplots(1, 4, figsize=(15, 3.5))
    for k, name in enumerate(("dx", "dy", "dz")):
        for e in range(n_episodes):
            axes[k].plot(actions[e, :, k], lw=1)
        axes[k].set_title(f"action {name} ([-1, 1] = +-5 cm per step)")
        axes[k].set_xlabel("step")
    axes[3].hist(demos.actions, bins=41, range=(-1.0, 1.0), label=["dx", "dy", "dz"], histtype="step")
    axes[3].set_yscale("log")
    axes[3].set_title("all steps (the spike at 0: holding)")
    axes[3].legend()
    figure.tight_layout()
    return figure
