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

Every public name is re-exported here: ``from latentpi_lite.tasks import letters`` then
``letters.load_character_trajectories()``. Units: the data file's (positions are the cumulative
sum of its velocities). The experiment around them is :mod:`latentpi_lite.experiments.letters.figures`.
"""

from latentpi_lite.tasks.letters.files import (
    KNOWN_SHA256,
    LABELLED_HALF_FILENAME,
    LABELLED_HALF_SHA256,
    LETTERS_PATH_ENV_VAR,
    PACKAGED_HALF_PATH,
    UCI_ARCHIVE_SHA256,
    UCI_ARCHIVE_URL,
    UCI_MAT_FILENAME,
    UCI_MAT_SHA256,
    LettersChecksumError,
    LettersDataNotFoundError,
    default_cache_dir,
    find_letters_file,
    known_locations,
    sha256_of_file,
)
from latentpi_lite.tasks.letters.reading import (
    CHANNELS,
    PAPER_LETTERS,
    LetterDataset,
    load_character_trajectories,
    read_letters_mat,
)
from latentpi_lite.tasks.letters.download import download_character_trajectories
from latentpi_lite.tasks.letters.preprocessing import (
    AffineScale,
    LetterSequences,
    to_padded_sequences,
    train_validation_split,
)
from latentpi_lite.tasks.letters.rollouts import (
    LatentWhitening,
    LetterRollouts,
    data_latents,
    frechet_curves,
    latent_whitening,
    rollout_letter,
    rollout_noise,
)
from latentpi_lite.tasks.letters.legibility import (
    LetterClassifier,
    resample_path,
    sequence_paths,
    validated_classifier,
)

__all__ = [
    "CHANNELS", "KNOWN_SHA256", "LABELLED_HALF_FILENAME", "LABELLED_HALF_SHA256", "LETTERS_PATH_ENV_VAR",
    "PACKAGED_HALF_PATH", "PAPER_LETTERS", "UCI_ARCHIVE_SHA256", "UCI_ARCHIVE_URL", "UCI_MAT_FILENAME",
    "UCI_MAT_SHA256",
    "AffineScale", "LatentWhitening", "LetterClassifier", "LetterDataset", "LetterRollouts", "LetterSequences", "LettersChecksumError",
    "LettersDataNotFoundError",
    "data_latents", "default_cache_dir", "latent_whitening", "resample_path", "sequence_paths",
    "validated_classifier", "download_character_trajectories", "find_letters_file",
    "frechet_curves", "known_locations", "load_character_trajectories", "read_letters_mat",
    "rollout_letter", "rollout_noise", "sha256_of_file", "to_padded_sequences", "train_validation_split",
]
