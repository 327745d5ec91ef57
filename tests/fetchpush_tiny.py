"""Tiny FetchPush settings shared by the FetchPush tests and the sweep stand-ins (seconds per job)."""

import dataclasses

from latentpi_lite.experiments.fetchpush import settings as fs

TINY = fs.FetchPushSettings(
    model=dataclasses.replace(fs.FetchPushSettings().model, latent_dim=4, integral_window=2, encoder_hidden=(16,),
                              decoder_hidden=(16,), action_weight=1.0),
    train=dataclasses.replace(fs.FetchPushSettings().train, max_epochs=1, patience=1, learning_rate=1e-3,
                              batch_size=32),
    data=fs.FetchPushData(n_train_demos=3, n_validation_demos=1),
    evaluation=fs.FetchPushEvaluation(n_test_episodes=2, noise_levels=(0.0, 0.01)),
    n_seeds=2, table_3_seeds=2, profile="quick",
)
