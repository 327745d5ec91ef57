"""Character Trajectories data: finding, reading both layouts, preprocessing, splitting.

The real labelled half (shared/data/character_trajectories/trajectories_train.mat) is read once
per module; every other file is a tiny .mat written here with scipy. Nothing reaches the network
(the download path is exercised with a file:// URL of a zip written here).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io

import latentpi_lite
from latentpi_lite import config
from latentpi_lite.tasks.letters import (
    download as letters_download, files as letters_files, preprocessing as letters_prep,
    reading as letters_reading
)


# ------------------------------------------------------------------------------------ helpers

def _cell(items) -> np.ndarray:
    cell = np.empty((1, len(items)), dtype=object)
    for index, item in enumerate(items):
        cell[0, index] = item
    return cell


def _tiny_samples(rng: np.random.Generator, lengths=(5, 8, 3, 6)) -> list[np.ndarray]:
    """(3, T) velocity arrays, as the files store them."""
    return [rng.normal(size=(3, length)) for length in lengths]


def write_official(path: Path, samples, labels_1based, key, consts_extra=None) -> Path:
    consts = {"charlabels": np.asarray([labels_1based], dtype=np.uint8), "key": _cell(list(key)),
              "sampfreq": 200}
    consts.update(consts_extra or {})
    scipy.io.savemat(path, {"mixout": _cell(samples), "consts": consts})
    return path


def write_half(path: Path, samples, labels_1based, key) -> Path:
    scipy.io.savemat(path, {"xtrain": _cell(samples),
                            "ytrain": np.asarray([labels_1based], dtype=np.uint8),
                            "key": _cell(list(key))})
    return path


@pytest.fixture(scope="module")
def shared_file() -> Path:
    path = letters_files.PACKAGED_HALF_PATH
    assert path.is_file(), f"the packaged labelled half is missing: {path}"
    return path


@pytest.fixture(scope="module")
def shared_dataset(shared_file) -> letters_reading.LetterDataset:
    return letters_reading.read_letters_mat(shared_file)


# ------------------------------------------------------------------------------- the real file

def test_shared_file_loads_with_readme_counts_and_hash(shared_file, shared_dataset):
    assert len(shared_dataset) == 1429
    assert shared_dataset.letter_key == tuple("abcdeghlmnopqrsuvwyz")
    counts = shared_dataset.counts()
    assert {k: counts[k] for k in letters_reading.PAPER_LETTERS} == {"a": 83, "m": 67, "o": 66, "q": 57}
    assert sum(counts.values()) == 1429
    digest = hashlib.sha256(shared_file.read_bytes()).hexdigest()
    assert shared_dataset.sha256 == digest == letters_files.LABELLED_HALF_SHA256
    lengths = shared_dataset.lengths
    assert lengths.min() == 109 and lengths.max() == 205
    assert "labelled half" in shared_dataset.source


def test_shared_file_values_match_an_independent_read(shared_file, shared_dataset):
    raw = scipy.io.loadmat(shared_file)
    for index in (0, 700, 1428):
        np.testing.assert_array_equal(shared_dataset.velocities[index], raw["xtrain"][0, index].T)
        assert shared_dataset.letters[index] == raw["key"][0, raw["ytrain"][0, index] - 1][0]


def test_known_locations_are_the_packaged_half_then_the_user_cache(tmp_path):
    places = letters_files.known_locations(tmp_path / "cache")
    assert places == [letters_files.PACKAGED_HALF_PATH,
                      tmp_path / "cache" / "latentpi" / "character_trajectories" / letters_files.UCI_MAT_FILENAME]
    package_dir = Path(latentpi_lite.__file__).resolve().parent     # latentpi_lite/
    assert letters_files.PACKAGED_HALF_PATH.is_relative_to(package_dir)     # found relative to the package


def test_packaged_half_ships_with_its_attribution_and_hash():
    readme = (letters_files.PACKAGED_HALF_PATH.parent / "README.md").read_text()
    assert "CC BY 4.0" in readme and "Ben H. Williams" in readme
    assert letters_files.LABELLED_HALF_SHA256 in readme


def test_padded_sequences_of_the_paper_letters_obey_cumsum_and_displacement(shared_dataset):
    selected = shared_dataset.select(letters_reading.PAPER_LETTERS)
    seqs = letters_prep.to_padded_sequences(shared_dataset, letters_reading.PAPER_LETTERS)
    n, t_max = len(selected), int(selected.lengths.max())
    assert seqs.positions.shape == (n, t_max, 3) == seqs.actions.shape
    assert seqs.observations.shape == (n, t_max, 3 + 4)
    assert seqs.letter_key == letters_reading.PAPER_LETTERS

    for i in range(0, n, 17):                        # brute-force loops on a spread of sequences
        velocity = selected.velocities[i]
        length = velocity.shape[0]
        assert seqs.lengths[i] == length
        running = np.zeros(3)
        for t in range(t_max):
            if t < length:
                running = running + velocity[t]
                np.testing.assert_allclose(seqs.positions[i, t], running, rtol=0, atol=1e-12)
            else:
                assert np.all(seqs.positions[i, t] == 0) and np.all(seqs.actions[i, t] == 0)
            assert seqs.mask[i, t] == (t < length)
            assert seqs.action_mask[i, t] == (t < length - 1)
        one_hot = np.zeros(4)
        one_hot[letters_reading.PAPER_LETTERS.index(selected.letters[i])] = 1
        np.testing.assert_array_equal(seqs.observations[i, :length, 3:], np.tile(one_hot, (length, 1)))
        assert np.all(seqs.observations[i, length:] == 0)

    # displacement relation in data units after undoing the normalisation
    displacement = seqs.positions[:, 1:] - seqs.positions[:, :-1]
    in_data_units = seqs.action_scale.denormalise(seqs.actions)[:, :-1]
    valid = seqs.action_mask[:, :-1]
    np.testing.assert_allclose(in_data_units[valid], displacement[valid], rtol=0, atol=1e-12)
    # min-max to [-1, 1] per channel over the valid steps
    np.testing.assert_allclose(seqs.actions[seqs.action_mask].min(axis=0), -1.0, atol=1e-12)
    np.testing.assert_allclose(seqs.actions[seqs.action_mask].max(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(seqs.observations[..., :3][seqs.mask].min(axis=0), -1.0, atol=1e-12)
    np.testing.assert_allclose(seqs.position_scale.denormalise(seqs.observations[..., :3])[seqs.mask],
                               seqs.positions[seqs.mask], rtol=0, atol=1e-10)
    # the shifted data start at rest, so every letter starts at the origin
    assert np.all(seqs.positions[:, 0] == 0)


def test_unnormalised_actions_are_exact_displacements(shared_dataset):
    seqs = letters_prep.to_padded_sequences(shared_dataset.select("o"), normalise=False, one_hot=False)
    assert seqs.observations.shape[-1] == 3
    np.testing.assert_array_equal(seqs.observations, seqs.positions)
    valid = seqs.action_mask[:, :-1]
    assert np.array_equal((seqs.positions[:, 1:] - seqs.positions[:, :-1])[valid],
                          seqs.actions[:, :-1][valid])
    # actions are the next velocity sample: a_t = v_{t+1}
    first = shared_dataset.select("o").velocities[0]
    np.testing.assert_allclose(seqs.actions[0, : len(first) - 1], first[1:], rtol=0, atol=1e-12)
    assert np.all(seqs.action_scale.half_range == 1) and np.all(seqs.action_scale.center == 0)


# ------------------------------------------------------------------------- tiny files, parsers

def test_official_layout_parser_reads_a_tiny_file(tmp_path):
    rng = np.random.default_rng(0)
    samples = _tiny_samples(rng)
    path = write_official(tmp_path / "tiny_official.mat", samples, [3, 1, 2, 3], "xyz")
    dataset = letters_reading.read_letters_mat(path)
    assert len(dataset) == 4 and dataset.letter_key == ("x", "y", "z")
    np.testing.assert_array_equal(dataset.labels, [2, 0, 1, 2])
    assert dataset.letters == ("z", "x", "y", "z")
    for parsed, written in zip(dataset.velocities, samples):
        np.testing.assert_array_equal(parsed, written.T)
    np.testing.assert_array_equal(dataset.lengths, [5, 8, 3, 6])
    assert "official" in dataset.source and dataset.path == path
    assert dataset.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_half_layout_parser_reads_a_tiny_file(tmp_path):
    rng = np.random.default_rng(1)
    samples = _tiny_samples(rng, lengths=(4, 7))
    dataset = letters_reading.read_letters_mat(write_half(tmp_path / "tiny_half.mat", samples, [2, 2], "ab"))
    assert dataset.counts() == {"a": 0, "b": 2}
    np.testing.assert_array_equal(dataset.velocities[1], samples[1].T)
    assert "labelled half" in dataset.source


def test_wrong_variables_name_the_file_and_what_was_found(tmp_path):
    path = tmp_path / "other.mat"
    scipy.io.savemat(path, {"trajectories": _cell([np.zeros((3, 4))]), "labels": np.ones((1, 1))})
    with pytest.raises(ValueError, match=r"other\.mat.*found \['labels', 'trajectories'\]"):
        letters_reading.read_letters_mat(path)
    only_mixout = tmp_path / "only_mixout.mat"
    scipy.io.savemat(only_mixout, {"mixout": _cell([np.zeros((3, 4))])})
    with pytest.raises(ValueError, match=r"only_mixout\.mat.*'consts' is missing"):
        letters_reading.read_letters_mat(only_mixout)


def test_consts_without_key_field_is_rejected(tmp_path):
    path = tmp_path / "nokey.mat"
    scipy.io.savemat(path, {"mixout": _cell([np.zeros((3, 4))]), "consts": {"charlabels": np.ones((1, 1))}})
    with pytest.raises(ValueError, match=r"nokey\.mat.*'consts'.*fields"):
        letters_reading.read_letters_mat(path)


def test_wrong_sample_shape_names_variable_and_sample(tmp_path):
    samples = [np.zeros((3, 5)), np.zeros((2, 5))]                     # sample 1 has 2 channels
    path = write_half(tmp_path / "bad_shape.mat", samples, [1, 1], "a")
    with pytest.raises(ValueError, match=r"bad_shape\.mat.*'xtrain' sample 1 .*shape \(2, 5\)"):
        letters_reading.read_letters_mat(path)


def test_nan_names_the_sample_index(tmp_path):
    samples = _tiny_samples(np.random.default_rng(2))
    samples[2][1, 1] = np.nan
    path = write_official(tmp_path / "nan.mat", samples, [1, 1, 1, 1], "a")
    with pytest.raises(ValueError, match=r"nan\.mat.*'mixout' sample 2 .*NaN.*\[1\]"):
        letters_reading.read_letters_mat(path)


def test_labels_outside_the_key_and_count_mismatch_are_rejected(tmp_path):
    samples = _tiny_samples(np.random.default_rng(3), lengths=(4, 4))
    with pytest.raises(ValueError, match=r"'ytrain' labels span 1\.\.3, expected 1\.\.2"):
        letters_reading.read_letters_mat(write_half(tmp_path / "range.mat", samples, [1, 3], "ab"))
    with pytest.raises(ValueError, match=r"'consts.charlabels' has 3 labels .* for 2 samples"):
        letters_reading.read_letters_mat(write_official(tmp_path / "count.mat", samples, [1, 1, 2], "ab"))


def test_not_a_mat_file_is_a_value_error_naming_it(tmp_path):
    path = tmp_path / "garbage.mat"
    path.write_bytes(b"this is not a MATLAB file at all" * 10)
    with pytest.raises(ValueError, match=r"garbage\.mat"):
        letters_reading.read_letters_mat(path)


def test_shared_file_name_with_other_content_fails_the_hash_check(tmp_path):
    path = write_half(tmp_path / letters_files.LABELLED_HALF_FILENAME,
                      _tiny_samples(np.random.default_rng(4), lengths=(4,)), [1], "a")
    with pytest.raises(letters_files.LettersChecksumError, match=letters_files.LABELLED_HALF_SHA256):
        letters_reading.read_letters_mat(path)
    assert len(letters_reading.read_letters_mat(path, check_hash=False)) == 1


# ------------------------------------------------------------------------------ finding the file

def test_missing_file_error_lists_every_place_searched(tmp_path, monkeypatch):
    places = [tmp_path / "first" / "a.mat", tmp_path / "second" / "b.mat"]
    with pytest.raises(letters_files.LettersDataNotFoundError) as caught:
        letters_files.find_letters_file(search_locations=places)
    assert isinstance(caught.value, FileNotFoundError)
    message = str(caught.value)
    for place in places:
        assert str(place) in message
    assert "download_character_trajectories" in message and config.LETTERS_PATH_ENV_VAR in message
    assert caught.value.searched == tuple(places)


def test_default_search_finds_the_first_existing_known_location(tmp_path, monkeypatch):
    existing = [p for p in letters_files.known_locations() if p.is_file()]
    assert letters_files.find_letters_file() == existing[0]
    later = write_half(tmp_path / "later.mat", _tiny_samples(np.random.default_rng(5)), [1] * 4, "a")
    assert letters_files.find_letters_file(search_locations=[tmp_path / "absent.mat", later]) == later


def test_env_var_and_explicit_path_precedence(tmp_path, shared_file):
    """The run context reads $LATENTPI_LETTERS_PATH; the path it gives beats the known places."""
    from latentpi_lite.context import RunContext

    rng = np.random.default_rng(6)
    from_env = write_half(tmp_path / "env.mat", _tiny_samples(rng, lengths=(4,)), [1], "a")
    folders = {config.FIGURES_ENV_VAR: str(tmp_path / "f"), config.RESULTS_ENV_VAR: str(tmp_path / "r")}
    ctx = RunContext.from_environment(environ={**folders, config.LETTERS_PATH_ENV_VAR: str(from_env)})
    assert ctx.letters_file == from_env
    assert letters_files.find_letters_file(ctx.letters_file) == from_env        # the given path beats known places
    assert len(letters_reading.load_character_trajectories(ctx.letters_file)) == 1
    with pytest.raises(letters_files.LettersDataNotFoundError, match="nowhere.mat"):
        letters_files.find_letters_file(tmp_path / "nowhere.mat")              # no silent fallback
    assert RunContext.from_environment(environ={**folders, config.LETTERS_PATH_ENV_VAR: " "}).letters_file is None
    assert letters_files.find_letters_file(None, search_locations=[shared_file]) == shared_file


def test_a_folder_resolves_to_the_known_file_inside(tmp_path):
    inside = write_half(tmp_path / letters_files.LABELLED_HALF_FILENAME,
                        _tiny_samples(np.random.default_rng(7), lengths=(4,)), [1], "a")
    assert letters_files.find_letters_file(tmp_path) == inside
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    with pytest.raises(letters_files.LettersDataNotFoundError, match=r"empty_dir/mixoutALL_shifted\.mat"):
        letters_files.find_letters_file(empty)


# ------------------------------------------------------------------------------ downloading

def _zip_bytes(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        for name, data in members.items():
            bundle.writestr(name, data)
    return buffer.getvalue()


def test_download_from_a_local_zip_checks_hash_unpacks_and_records(tmp_path, capsys):
    mat = write_official(tmp_path / "src.mat", _tiny_samples(np.random.default_rng(8)), [1, 2, 1, 2], "ab")
    archive = _zip_bytes({f"data/{letters_files.UCI_MAT_FILENAME}": mat.read_bytes(), "trajectories.names": b"x"})
    zip_path = tmp_path / "character+trajectories.zip"
    zip_path.write_bytes(archive)
    url = zip_path.as_uri()
    cache = tmp_path / "cache"

    with pytest.raises(letters_files.LettersChecksumError, match="nothing written"):
        letters_download.download_character_trajectories(cache, url=url, expected_sha256="0" * 64)
    assert not (cache / letters_files.UCI_MAT_FILENAME).exists()

    target = letters_download.download_character_trajectories(cache, url=url, expected_sha256=None,
                                                      expected_mat_sha256=None)
    archive_sha = hashlib.sha256(archive).hexdigest()
    assert archive_sha in capsys.readouterr().out                       # printed to be pinned
    assert target.read_bytes() == mat.read_bytes()
    record = json.loads((cache / "download_record.json").read_text())
    assert record["archive_sha256"] == archive_sha
    assert record["mat_sha256"] == hashlib.sha256(mat.read_bytes()).hexdigest()
    assert letters_files.find_letters_file(cache) == target
    assert letters_reading.read_letters_mat(target, check_hash=False).counts() == {"a": 2, "b": 2}

    pinned = letters_download.download_character_trajectories(cache, url=url, expected_sha256=archive_sha,
                                                      expected_mat_sha256=record["mat_sha256"],
                                                      overwrite=True)
    assert pinned == target


def test_download_rejects_a_zip_without_the_mat_and_unreachable_urls(tmp_path):
    zip_path = tmp_path / "wrong.zip"
    zip_path.write_bytes(_zip_bytes({"readme.txt": b"no data"}))
    with pytest.raises(ValueError, match=r"no mixoutALL_shifted\.mat.*readme\.txt"):
        letters_download.download_character_trajectories(tmp_path / "c", url=zip_path.as_uri(),
                                                expected_sha256=None, expected_mat_sha256=None)
    with pytest.raises(ConnectionError, match="could not download"):
        letters_download.download_character_trajectories(tmp_path / "c", url=(tmp_path / "absent.zip").as_uri(),
                                                expected_sha256=None)


# ------------------------------------------------------------------------ select, scales, padding

def test_select_reindexes_labels_in_the_order_given(tmp_path):
    samples = _tiny_samples(np.random.default_rng(9))
    dataset = letters_reading.read_letters_mat(write_official(tmp_path / "s.mat", samples, [1, 2, 3, 2], "abc"))
    chosen = dataset.select(("c", "b"))
    assert chosen.letter_key == ("c", "b")
    np.testing.assert_array_equal(chosen.sample_ids, [1, 2, 3])
    np.testing.assert_array_equal(chosen.labels, [1, 0, 1])
    assert chosen.letters == ("b", "c", "b")
    np.testing.assert_array_equal(chosen.velocities[1], samples[2].T)
    with pytest.raises(ValueError, match=r"\['q'\] are not in"):
        dataset.select("aq")
    with pytest.raises(ValueError, match="repeated"):
        dataset.select("aa")


def test_affine_scale_round_trip_and_constant_channel():
    values = np.array([[0.0, 5.0, 2.0], [4.0, -3.0, 2.0], [1.0, 1.0, 2.0]])
    scale = letters_prep.AffineScale.fit_min_max(values)
    np.testing.assert_allclose(scale.center, [2.0, 1.0, 2.0])
    np.testing.assert_allclose(scale.half_range, [2.0, 4.0, 1.0])          # constant -> 1
    normalised = scale.normalise(values)
    np.testing.assert_allclose(normalised[:, :2].min(axis=0), -1)
    np.testing.assert_allclose(normalised[:, :2].max(axis=0), 1)
    np.testing.assert_allclose(scale.denormalise(normalised), values, atol=1e-15)
    again = letters_prep.AffineScale.from_dict(json.loads(json.dumps(scale.to_dict())))
    np.testing.assert_array_equal(again.center, scale.center)
    np.testing.assert_array_equal(again.half_range, scale.half_range)
    with pytest.raises(ValueError, match="channels"):
        scale.normalise(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="positive half_range"):
        letters_prep.AffineScale(np.zeros(2), np.array([1.0, 0.0]))


def test_given_scales_pad_to_and_subset(tmp_path):
    rng = np.random.default_rng(10)
    dataset = letters_reading.read_letters_mat(write_half(tmp_path / "p.mat", _tiny_samples(rng), [1, 2, 1, 2], "ab"))
    train = letters_prep.to_padded_sequences(dataset.select("a"), pad_to=10)
    other = letters_prep.to_padded_sequences(dataset.select("ab"), action_scale=train.action_scale,
                                        position_scale=train.position_scale, pad_to=10)
    assert train.max_length == other.max_length == 10 and other.obs_dim == 3 + 2
    unnormalised = letters_prep.to_padded_sequences(dataset, normalise=False, pad_to=10)
    np.testing.assert_allclose(other.actions[other.action_mask],
                               train.action_scale.normalise(unnormalised.actions)[other.action_mask],
                               rtol=0, atol=1e-12)
    part = other.subset([3, 1])
    np.testing.assert_array_equal(part.lengths, other.lengths[[3, 1]])
    np.testing.assert_array_equal(part.observations, other.observations[[3, 1]])
    assert part.action_scale is other.action_scale and part.max_length == 10
    with pytest.raises(ValueError, match="pad_to=7 is shorter"):
        letters_prep.to_padded_sequences(dataset, pad_to=7)
    with pytest.raises(ValueError, match="identity scales"):
        letters_prep.to_padded_sequences(dataset, normalise=False, action_scale=train.action_scale)
    with pytest.raises(ValueError, match=r"indices span"):
        other.subset([4])


# ------------------------------------------------------------------------------------ splitting

def test_split_is_deterministic_disjoint_and_complete():
    train, validation = letters_prep.train_validation_split(100, 0.2, seed=3)
    assert len(validation) == 20 and len(train) == 80
    assert np.array_equal(np.sort(np.concatenate([train, validation])), np.arange(100))
    again = letters_prep.train_validation_split(100, 0.2, seed=3)
    assert np.array_equal(again[0], train) and np.array_equal(again[1], validation)
    other = letters_prep.train_validation_split(100, 0.2, seed=4)
    assert not np.array_equal(other[1], validation)
    assert len(letters_prep.train_validation_split(5, 0.0, seed=0)[1]) == 0
    assert len(letters_prep.train_validation_split(9, 0.3, seed=0)[1]) == 3          # round(2.7)


def test_stratified_split_takes_the_fraction_of_every_label():
    labels = np.array([0] * 40 + [1] * 10 + [2] * 30)
    train, validation = letters_prep.train_validation_split(len(labels), 0.1, seed=0, labels=labels)
    assert np.bincount(labels[validation]).tolist() == [4, 1, 3]
    assert np.intersect1d(train, validation).size == 0 and len(train) + len(validation) == 80


@pytest.mark.parametrize("args", [(0, 0.1, 0), (10, 1.0, 0), (10, -0.1, 0), (10, 0.1, -1), (10, 0.1, 1.5)])
def test_split_rejects_bad_arguments(args):
    with pytest.raises(ValueError):
        letters_prep.train_validation_split(*args)
