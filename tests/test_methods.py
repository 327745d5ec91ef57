"""The method registry (latentpi_lite.experiments.methods): what each method reads, and the configs it builds."""

import ast
import dataclasses
from pathlib import Path

import pytest

import latentpi_lite
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.fetchpush import job as fetchpush_job
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.runner.jobs import job_key

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)

INPUTS: dict = {}                 # no demonstration files: the keys below compare jobs with the same inputs
SKILLS = {"bc": None, "mdn": 2, "latent_p": 2, "latent_pi": 2}


def _key(method: str, settings: fs.FetchPushSettings) -> str:
    return job_key(ef.make_job(method, SKILLS[method], 1.0, 0, settings, INPUTS))


def test_every_model_and_training_setting_is_read_by_some_method_and_names_a_field():
    """A setting no method reads would be in no job's key: adding a ModelConfig field fails here
    until a registry entry says who reads it."""
    settings = fs.FetchPushSettings()
    shared = {name for name in settings.as_params() if name.startswith(("model.", "train."))} | {"train.threads"}
    read = {name for method in methods.METHODS.values() for name in method.reads}
    assert read == shared
    fields = {"model": {f.name for f in dataclasses.fields(ModelConfig)},
              "train": {f.name for f in dataclasses.fields(TrainConfig)}}
    for method in methods.METHODS.values():
        assert len(set(method.reads)) == len(method.reads), method.name
        for name in method.reads:
            part, field = name.split(".", 1)
            assert field in fields[part], (method.name, name)
    assert methods.METHODS["latent_pi"].reads and set(methods.METHODS["latent_pi"].reads) == shared


@pytest.mark.parametrize("setting, value, readers", [
    ("model.integral_window", TINY.model.integral_window + 1, {"latent_pi"}),
    ("model.window_reset_in_training", not TINY.model.window_reset_in_training, {"latent_pi"}),
    ("model.kl_latent_weight", 0.5, {"latent_p", "latent_pi"}),
    ("model.action_weight", 3.0, {"latent_p", "latent_pi"}),
    ("train.select_by", "loss" if TINY.train.select_by == "action" else "action", {"latent_p", "latent_pi"}),
    ("model.action_std_floor", 0.3, {"mdn", "latent_p", "latent_pi"}),
    ("model.normalizer_std_floor", 0.01, {"bc", "mdn", "latent_p", "latent_pi"}),
])
def test_a_setting_is_in_the_params_and_key_of_exactly_the_methods_that_read_it(setting, value, readers):
    changed = replace_fields(TINY, {setting: value})
    for method in methods.METHODS:
        job = ef.make_job(method, SKILLS[method], 1.0, 0, TINY, INPUTS)
        assert (setting in dict(job.params)) == (method in readers), method
        assert (_key(method, changed) != _key(method, TINY)) == (method in readers), method


def test_each_method_builds_its_own_model_and_training_configs():
    """Head and C from the registry; an unread action weight or window restart takes the neutral value."""
    settings = replace_fields(TINY, {"model.action_weight": 3.0, "model.window_reset_in_training": True})
    expected = {"bc": ("bc", 1, 1.0, False), "mdn": ("mdn", 2, 1.0, False),
                "latent_p": ("p", 2, 3.0, False), "latent_pi": ("pi", 2, 3.0, True)}
    for name, method in methods.METHODS.items():
        model = method.model_config(settings.model, SKILLS[name])
        assert (model.head, model.n_skills, model.action_weight, model.window_reset_in_training) == expected[name]
        # every setting the method reads is the settings' value
        assert all(getattr(model, field.split(".", 1)[1]) == getattr(settings.model, field.split(".", 1)[1])
                   for field in method.reads if field.startswith("model."))
        assert fetchpush_job.model_config(name, SKILLS[name], settings) == model
        train = fetchpush_job.train_config(name, 7, settings)
        assert train == method.train_config(settings.train, 7) == dataclasses.replace(settings.train, seed=7)


def test_the_job_builds_its_configs_through_the_registry(monkeypatch):
    """job.model_config / train_config hand the settings to the method's entry (no head logic of their own)."""
    seen = []
    monkeypatch.setattr(methods.Method, "model_config", lambda self, model, n_skills: seen.append(
        ("model", self.name, n_skills)) or "model config")
    monkeypatch.setattr(methods.Method, "train_config", lambda self, train, seed: seen.append(
        ("train", self.name, seed)) or "train config")
    assert fetchpush_job.model_config("latent_p", 4, TINY) == "model config"
    assert fetchpush_job.train_config("mdn", 3, TINY) == "train config"
    assert seen == [("model", "latent_p", 4), ("train", "mdn", 3)]


def test_from_job_expects_exactly_the_params_of_the_jobs_method():
    job = ef.make_job("bc", None, 1.0, 0, TINY, INPUTS)
    assert fs.FetchPushSettings.from_job(job).job_params("bc") == dict(job.params)
    extra = dataclasses.replace(job, params=job.params + (("model.integral_window", 4),))
    with pytest.raises(ValueError, match=r"unknown \['model.integral_window'\]"):
        fs.FetchPushSettings.from_job(extra)
    pi = ef.make_job("latent_pi", 2, 1.0, 0, TINY, INPUTS)
    short = dataclasses.replace(pi, params=tuple(p for p in pi.params if p[0] != "model.integral_window"))
    with pytest.raises(ValueError, match=r"missing \['model.integral_window'\]"):
        fs.FetchPushSettings.from_job(short)


def _method_name_comparisons(tree: ast.AST) -> list[int]:
    """Lines of comparisons (``==``, ``!=``, ``in``, ...) with a method's name as a string literal."""
    def names(node: ast.AST) -> set[str]:
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            return {node.value}
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return {n.value for n in node.elts if isinstance(n, ast.Constant) and isinstance(n.value, str)}
        return set()

    return [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Compare)
            and any(names(side) & set(methods.METHODS) for side in (node.left, *node.comparators))]


def test_no_method_name_is_tested_outside_the_registry():
    """What a method reads and the configs it trains with are the registry's to say: no
    ``method == "latent_pi"`` in the experiments, which build the configs. (The core branches on
    its heads, one of them named ``"bc"``; the verdicts pick the rows they judge.)"""
    package = Path(latentpi_lite.__file__).parent
    found = {}
    for path in sorted((package / "experiments").rglob("*.py")):
        if path == Path(methods.__file__):
            continue
        lines = _method_name_comparisons(ast.parse(path.read_text(encoding="utf-8")))
        if lines:
            found[str(path.relative_to(package))] = lines
    assert found == {}
    # the scan sees such a comparison
    assert _method_name_comparisons(ast.parse('ok = method == "latent_pi" or name in ("bc", "x")')) == [1, 1]
