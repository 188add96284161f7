"""Fisher's linear discriminant on (d_m, v_m, delta_m) into imprinted / non-imprinted / avoiding (paper, VI-A:
trained on one series, 97 % correct on two others), its scores, and the d_m-v_m scatter of Fig. 7.

The model is fitted with scikit-learn's LinearDiscriminantAnalysis and saved as JSON of its coefficients (no
pickle: a model file is data, safe to share, readable in R), so predicting needs only numpy:
class = argmax(x @ coef.T + intercept). A chick that never moved has no delta_m: it is given pi/2, the mean
|angle| of directions unrelated to the robot, so that it is classified on d_m and v_m.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poulbot.analysis.features import FeatureTable
from poulbot.chicks import AVOIDING, CLASS_CODES, CLASS_NAMES, IMPRINTED, NON_IMPRINTED

FEATURES = ("d_m", "v_m", "delta_m_rad")
MODEL_FORMAT = "poulbot-lda-1"
CLASS_COLOURS = {IMPRINTED: "#2a9d3a", NON_IMPRINTED: "#3060d0", AVOIDING: "#d03030"}


class ModelError(ValueError):
    pass


def feature_matrix(table: FeatureTable) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) features with delta_m imputed, and an (N,) mask of the rows that can be used (d_m and v_m known)."""
    x = table.matrix(FEATURES).copy()
    x[:, 2] = np.where(np.isfinite(x[:, 2]), x[:, 2], np.pi / 2)
    return x, np.all(np.isfinite(x), axis=1)


@dataclass
class LdaModel:
    classes: np.ndarray     # (K,) class codes
    coef: np.ndarray        # (K, 3) (for two classes, sklearn's single row is expanded to two)
    intercept: np.ndarray   # (K,)
    scalings: np.ndarray    # (3, D) discriminant axes (for plots)
    xbar: np.ndarray        # (3,)
    trained_on: list[str]
    training_accuracy: float

    def decision(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) @ self.coef.T + self.intercept

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.classes[np.argmax(self.decision(x), axis=1)] if len(x) else np.empty(0, dtype=int)

    def transform(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.xbar) @ self.scalings

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({
            "format": MODEL_FORMAT, "features": list(FEATURES),
            "classes": [CLASS_NAMES[int(c)] for c in self.classes], "coef": self.coef.tolist(),
            "intercept": self.intercept.tolist(), "scalings": self.scalings.tolist(), "xbar": self.xbar.tolist(),
            "trained_on": self.trained_on, "training_accuracy": self.training_accuracy}, indent=1) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> "LdaModel":
        path = Path(path)
        try:
            document = json.loads(path.read_text())
            if document.get("format") != MODEL_FORMAT or document.get("features") != list(FEATURES):
                raise ModelError(f"{path}: not a {MODEL_FORMAT} model on {FEATURES} (write one with "
                                 f"`poulbot analyze --train SERIES --save-model FILE`)")
            codes = {name: code for code, name in CLASS_NAMES.items()}
            model = cls(np.array([codes[c] for c in document["classes"]]), np.array(document["coef"], float),
                        np.array(document["intercept"], float), np.array(document["scalings"], float),
                        np.array(document["xbar"], float), list(document.get("trained_on", [])),
                        float(document.get("training_accuracy", np.nan)))
        except (OSError, ValueError, KeyError, TypeError) as error:
            if isinstance(error, ModelError):
                raise
            raise ModelError(f"{path}: cannot read the model ({error})") from None
        if model.coef.shape != (len(model.classes), len(FEATURES)) or model.intercept.shape != (len(model.classes),):
            raise ModelError(f"{path}: coefficient shapes do not match {len(model.classes)} classes")
        return model


def train(table: FeatureTable) -> LdaModel:
    """Fit on the chicks of `table` whose class is known."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    x, usable = feature_matrix(table)
    usable &= np.isin(table.true_class, CLASS_CODES)
    y = table.true_class[usable]
    if len(np.unique(y)) < 2:
        raise ModelError(f"training needs chicks of at least two known classes; got {len(y)} labelled chicks of "
                         f"{sorted(CLASS_NAMES[int(c)] for c in np.unique(y))}")
    lda = LinearDiscriminantAnalysis(solver="svd").fit(x[usable], y)
    coef, intercept = lda.coef_, lda.intercept_
    if len(lda.classes_) == 2:  # sklearn keeps one row for two classes: class 1 vs class 0
        coef, intercept = np.vstack([-coef, coef]) / 2, np.array([-intercept[0], intercept[0]]) / 2
    model = LdaModel(lda.classes_.astype(int), coef, intercept, lda.scalings_, lda.xbar_,
                     sorted(set(table.recording)), 0.0)
    model.training_accuracy = float(np.mean(model.predict(x[usable]) == y))
    return model


@dataclass
class Scores:
    accuracy: float
    confusion: np.ndarray   # (3, 3): rows true class, columns predicted, in CLASS_CODES order
    count: int

    def as_dict(self) -> dict:
        return {"accuracy": self.accuracy, "count": self.count, "classes": [CLASS_NAMES[c] for c in CLASS_CODES],
                "confusion_rows_true_columns_predicted": self.confusion.tolist()}

    def confusion_text(self) -> str:
        names = [CLASS_NAMES[c] for c in CLASS_CODES]
        width = max(len(n) for n in names) + 2
        lines = ["true \\ predicted".ljust(width + 4) + "".join(n.rjust(width) for n in names)]
        for name, row in zip(names, self.confusion):
            lines.append(name.ljust(width + 4) + "".join(str(int(v)).rjust(width) for v in row))
        return "\n".join(lines)


def predict(model: LdaModel, table: FeatureTable) -> np.ndarray:
    """Predicted class code per chick (0 where the features are unknown)."""
    x, usable = feature_matrix(table)
    predicted = np.zeros(len(table), dtype=int)
    predicted[usable] = model.predict(x[usable])
    return predicted


def score(true_class: np.ndarray, predicted: np.ndarray) -> Scores:
    """Accuracy and confusion over the chicks with a known class (an unclassifiable chick counts as wrong)."""
    known = np.isin(true_class, CLASS_CODES)
    truth, guess = true_class[known], predicted[known]
    confusion = np.array([[np.sum((truth == a) & (guess == b)) for b in CLASS_CODES] for a in CLASS_CODES])
    return Scores(float(np.mean(truth == guess)) if len(truth) else float("nan"), confusion, int(len(truth)))


def scatter_plot(table: FeatureTable, predicted: np.ndarray, path: str | Path, title: str = "") -> Path:
    """d_m against v_m per chick, coloured by predicted class; a ring marks a chick whose known class differs
    (the paper's Fig. 7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(6, 4.5), dpi=100)
    d, v = table.values["d_m"], table.values["v_m"]
    for code in CLASS_CODES:
        chosen = predicted == code
        axes.scatter(d[chosen], v[chosen], s=28, c=CLASS_COLOURS[code], label=f"{CLASS_NAMES[code]} ({chosen.sum()})")
    wrong = np.isin(table.true_class, CLASS_CODES) & (table.true_class != predicted)
    if np.any(wrong):
        axes.scatter(d[wrong], v[wrong], s=90, facecolors="none", edgecolors="black", label="misclassified")
    axes.set_xlabel("mean chick-robot distance d_m (m)")
    axes.set_ylabel("mean speed v_m (m/s)")
    axes.set_title(title or "individual test: Fisher's linear discriminant (Fig. 7)")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path
