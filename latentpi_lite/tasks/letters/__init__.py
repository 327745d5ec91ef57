"""The letter-writing task: Character Trajectories data, closed-loop noisy rollouts, Fig. 2 curves.

======================== ==========================================================================
module                   holds
======================== ==========================================================================
:mod:`.files`            file names, pinned hashes, :func:`find_letters_file` (where the data is)
:mod:`.download`         :func:`download_character_trajectories` (explicit only, never in tests)
:mod:`.reading`          :func:`read_letters_mat` -> :class:`LetterDataset` (raw velocities, labels)
:mod:`.preprocessing`    :func:`to_padded_sequences` -> :class:`LetterSequences`, :class:`AffineScale`,
                         :func:`train_validation_split`
:mod:`.rollouts`         :func:`rollout_letter`, :func:`data_latents`, :func:`latent_whitening`,
                         :func:`frechet_curves`
:mod:`.legibility`       :class:`LetterClassifier` (1-NN on pen paths), :func:`validated_classifier`
======================== ==========================================================================

Import the submodule, e.g. ``from latentpi_lite.tasks.letters import reading``; this package file
imports nothing. Units: the data file's (positions are the cumulative sum of its velocities). The
experiment around them is :mod:`latentpi_lite.experiments.letters.figures`.
"""
