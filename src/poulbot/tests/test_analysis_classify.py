"""Fisher's linear discriminant on three simulated individual-test series (the population model of the
kinematic arena, different seeds, 20 chicks each, one chick per test with the random-walking robot of
individual_test.yaml): trained on one series, it must sort the chicks of the two others into imprinted /
non-imprinted / avoiding at least as well as the paper's 97 %. The model saved as JSON predicts the same."""
import numpy as np
import pytest

from poulbot.analysis import classify
from poulbot.analysis.features import FeatureTable, recording_features
from poulbot.chicks import CLASS_CODES
from poulbot.sim.recordings import individual_series

SEEDS = (1, 2, 3)
CHICKS = 20


@pytest.fixture(scope="module")
def series():
    return [FeatureTable.concatenate([recording_features(t) for t in individual_series(seed, CHICKS, 30.0, 0.25)])
            for seed in SEEDS]


def test_trained_on_one_series_it_classifies_the_two_others_at_least_97_percent(series, tmp_path):
    model = classify.train(series[0])
    others = FeatureTable.concatenate(series[1:])
    predicted = classify.predict(model, others)
    scores = classify.score(others.true_class, predicted)
    print(f"\ntrained on series {SEEDS[0]} ({len(series[0])} chicks, training accuracy "
          f"{model.training_accuracy:.1%}); on series {SEEDS[1:]} ({scores.count} chicks): {scores.accuracy:.1%}")
    print(scores.confusion_text())
    for seed, table in zip(SEEDS[1:], series[1:]):
        print(f"series {seed}: {classify.score(table.true_class, classify.predict(model, table)).accuracy:.1%}")
    assert scores.count == 2 * CHICKS
    assert all(np.sum(others.true_class == c) > 0 for c in CLASS_CODES)  # every class is there to be found
    assert scores.confusion.sum() == 2 * CHICKS
    assert scores.accuracy >= 0.97
    classify.scatter_plot(others, predicted, tmp_path / "fig7.png")
    assert (tmp_path / "fig7.png").stat().st_size > 10_000


def test_whichever_series_it_is_trained_on_it_reaches_97_percent_on_the_two_others(series):
    for index, seed in enumerate(SEEDS):
        model = classify.train(series[index])
        others = FeatureTable.concatenate([t for i, t in enumerate(series) if i != index])
        scores = classify.score(others.true_class, classify.predict(model, others))
        print(f"trained on series {seed}: {scores.accuracy:.1%} on the two others; confusion "
              f"{scores.confusion.tolist()}")
        assert scores.accuracy >= 0.97


def test_the_saved_model_predicts_as_the_trained_one_and_a_foreign_file_is_refused(series, tmp_path):
    model = classify.train(series[1])
    loaded = classify.LdaModel.load(model.save(tmp_path / "lda.json"))
    table = series[2]
    assert np.array_equal(classify.predict(loaded, table), classify.predict(model, table))
    np.testing.assert_allclose(loaded.decision(table.matrix()), model.decision(table.matrix()))
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(classify.ModelError, match="other.json"):
        classify.LdaModel.load(tmp_path / "other.json")


def test_the_discriminant_agrees_with_scikit_learn(series):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    x, usable = classify.feature_matrix(series[0])
    reference = LinearDiscriminantAnalysis().fit(x[usable], series[0].true_class[usable])
    x2, _ = classify.feature_matrix(series[1])
    assert np.array_equal(classify.train(series[0]).predict(x2), reference.predict(x2))
