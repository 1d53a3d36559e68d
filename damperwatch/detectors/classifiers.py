"""Learned detectors: features -> scaler -> classifier for the failed damper, plus a
regressor for its remaining damping.

The feature step (:class:`~damperwatch.detectors.features.RecordFeatures`)
turns records into a matrix; everything after it is a scikit-learn estimator
on arrays (:class:`DamperClassifier` and :class:`SeverityRegressor`, wrapping
the pipelines of :func:`make_classifier` and :func:`make_regressor`), which
pass scikit-learn's estimator checks.

Cross-validation holds out track realisations *and* speeds at once
(:class:`RealisationSpeedSplit`): a fold tests on realisations and speeds that
the training part never saw, so a model that memorised one track or one
speed is found out.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Iterator, Sequence

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin, TransformerMixin
from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.linear_model import LogisticRegression, Ridge
from sklearn.model_selection import GroupKFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted

try:
    from sklearn.utils.validation import validate_data
except ImportError:  # scikit-learn < 1.6

    def validate_data(estimator, X, y="no_validation", reset=True, **kwargs):
        return estimator._validate_data(X, y, reset=reset, **kwargs)

from damperwatch.detectors.base import FAULT_LABELS, LABELS, DamperDetector
from damperwatch.detectors.features import CORNER_POINTS, RecordFeatures
from damperwatch.detectors.point_margins import margin_rule
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record

__all__ = [
    "MODELS",
    "SPEED_MARGIN",
    "ClassifierDetector",
    "DamperBlocks",
    "DamperClassifier",
    "RealisationSpeedSplit",
    "SeverityRegressor",
    "SpeedInteractions",
    "cross_validate_models",
    "cv_groups",
    "make_classifier",
    "make_regressor",
]

#: Speeds further than this [km/h] outside the training range draw a warning.
SPEED_MARGIN = 5.0
#: Classifier families ``make_classifier`` knows.
MODELS: tuple[str, ...] = ("logistic", "hgb", "forest")


class SpeedInteractions(TransformerMixin, BaseEstimator):
    """Append every feature times the standardised speed and its square.

    Every feature's relation to the damper state changes with speed (the
    wheelbase filter sets how much bounce and pitch the track excites, and the
    excited band ends at ``V / 3 m``); a linear model sees that through these
    products.

    Parameters
    ----------
    column : int or None
        Index of the speed column; None passes the features through unchanged.
    degree : int
        Highest power of the speed multiplying the features (0, 1 or 2).

    Attributes
    ----------
    n_features_in_ : int
    speed_mean_, speed_scale_ : float
        Mean and standard deviation of the speed column in the training data;
        the products use ``s = (speed - speed_mean_) / speed_scale_``.
    s_range_ : (float, float)
        Range of ``s`` in the training data; ``s`` is clipped to it, so the
        model extrapolates flat beyond the trained speeds instead of along a
        parabola.
    """

    def __init__(self, column: int | None = -1, degree: int = 2) -> None:
        self.column = column
        self.degree = degree

    def fit(self, X, y=None):
        """Learn the speed's mean and scale; returns ``self``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            Feature matrix; column ``column`` holds the speed [km/h].
        y : None
            Ignored; present for scikit-learn compatibility.
        """
        X = validate_data(self, X)
        if self.degree not in (0, 1, 2):
            raise ParameterError(f"degree must be 0, 1 or 2, got {self.degree!r}")
        if self.column is not None and not -X.shape[1] <= self.column < X.shape[1]:
            raise ParameterError(f"speed column {self.column} is outside the "
                                 f"{X.shape[1]} features")
        speed = X[:, self.column] if self.column is not None else np.zeros(1)
        self.speed_mean_ = float(np.mean(speed))
        self.speed_scale_ = float(np.std(speed)) or 1.0
        s = (speed - self.speed_mean_) / self.speed_scale_
        self.s_range_ = (float(np.min(s)), float(np.max(s)))
        return self

    def transform(self, X):
        """Features, then features times ``s``, then times ``s**2``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        ndarray, shape (n_samples, n_features * (1 + degree))
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        if self.column is None or self.degree == 0:
            return X
        s = np.clip((X[:, [self.column]] - self.speed_mean_) / self.speed_scale_, *self.s_range_)
        return np.hstack([X * s**k for k in range(self.degree + 1)])


class DamperBlocks(TransformerMixin, BaseEstimator):
    """A shared block of features plus one block per failed damper, so a linear model
    becomes a shared model plus one deviation per damper.

    The first ``n_groups`` input columns are the one-hot failed damper ``W``;
    the output is ``[W, Z, Z * W_1, ..., Z * W_g]`` with ``Z`` the other
    columns.  The four dampers sit at mirror-image corners, so the same
    feature (say the roll-bounce coupling) grows with the severity with
    opposite signs for two of them: a single linear model could not fit both.
    A ridge penalty shrinks each damper's deviation towards the shared model.

    Parameters
    ----------
    n_groups : int
        Number of leading one-hot columns.

    Attributes
    ----------
    n_features_in_ : int
    """

    def __init__(self, n_groups: int = 4) -> None:
        self.n_groups = n_groups

    def fit(self, X, y=None):
        """Check the input; returns ``self``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            One-hot damper columns (the first ``n_groups``) followed by the features.
        y : None
            Ignored; present for scikit-learn compatibility.
        """
        X = validate_data(self, X)
        if not (isinstance(self.n_groups, int) and 1 <= self.n_groups < X.shape[1]):
            raise ValueError(f"n_groups must be an integer in [1, n_features), got "
                             f"{self.n_groups!r} for {X.shape[1]} feature(s)")
        return self

    def transform(self, X):
        """``[W, Z, Z * W_1, ..., Z * W_g]``, shape (n_samples, g + (g + 1) (n_features - g)).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            One-hot damper columns (the first ``n_groups``) followed by the features.
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        W, Z = X[:, :self.n_groups], X[:, self.n_groups:]
        return np.hstack([W, Z, (Z[:, None, :] * W[:, :, None]).reshape(len(X), -1)])


def make_classifier(model: str = "logistic", random_state: int | None = 0,
                    speed_column: int | None = -1) -> Pipeline:
    """The array part of the classifier: scaling, then the model.

    Parameters
    ----------
    model : {"logistic", "hgb", "forest"}
        Multinomial logistic regression on the standardised features and
        their products with the speed (:class:`SpeedInteractions`); histogram
        gradient boosting; or a random forest.  All with balanced class
        weights, so the healthy class weighs as much as each damper whatever
        the dataset's proportions.
    random_state : int or None
        Seed of the model's randomness (the logistic regression has none).
    speed_column : int or None
        Column of the speed among the features, for the logistic model's
        speed interactions (None: no speed feature).
    """
    if model == "logistic":
        return Pipeline([
            ("scale", StandardScaler()),
            ("speed", SpeedInteractions(column=speed_column, degree=2)),
            ("model", LogisticRegression(C=1.0, max_iter=5000, class_weight="balanced")),
        ])
    if model == "hgb":
        est = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.1,
                                             l2_regularization=1.0, class_weight="balanced",
                                             random_state=random_state)
    elif model == "forest":
        est = RandomForestClassifier(n_estimators=100, min_samples_leaf=2,
                                     class_weight="balanced", n_jobs=1,
                                     random_state=random_state)
    else:
        raise ParameterError(f"unknown classifier model {model!r}; choose one of {list(MODELS)}")
    return Pipeline([("scale", StandardScaler()), ("model", est)])


def make_regressor(speed_column: int | None = -1, alpha: float = 1.0,
                   n_groups: int = 4) -> Pipeline:
    """The severity pipeline: one ridge regression per failed damper on the
    features and their speed products.

    Input: ``[one-hot failed damper (n_groups columns), features]``.  Steps:
    :class:`SpeedInteractions`, :class:`DamperBlocks`, ``StandardScaler``,
    ``Ridge``.

    Parameters
    ----------
    speed_column : int or None
        Column of the speed in the input (one-hot columns included).
    alpha : float
        Ridge penalty.
    n_groups : int
        Number of leading one-hot columns.
    """
    return Pipeline([
        ("speed", SpeedInteractions(column=speed_column, degree=2)),
        ("blocks", DamperBlocks(n_groups=n_groups)),
        ("scale", StandardScaler()),
        ("model", Ridge(alpha=alpha)),
    ])


class DamperClassifier(ClassifierMixin, BaseEstimator):
    """The array part of :class:`ClassifierDetector`: feature matrix -> failed damper.

    A scikit-learn classifier whose parameters are plain values; ``fit``
    builds the pipeline of :func:`make_classifier` afresh (so it passes
    scikit-learn's estimator checks, which a bare ``Pipeline`` mutating its
    ``steps`` would not).

    Parameters
    ----------
    model : {"logistic", "hgb", "forest"}
    speed_column : int or None
        Column of the speed among the features (for the logistic model).
    random_state : int or None

    Attributes
    ----------
    pipeline_ : Pipeline
    classes_ : ndarray
    n_features_in_ : int
    """

    def __init__(self, model: str = "logistic", speed_column: int | None = -1,
                 random_state: int | None = 0) -> None:
        self.model = model
        self.speed_column = speed_column
        self.random_state = random_state

    def fit(self, X, y):
        """Fit the pipeline; returns ``self``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
        y : array-like, shape (n_samples,)
        """
        X, y = validate_data(self, X, y)
        check_classification_targets(y)
        self.pipeline_ = make_classifier(self.model, self.random_state,
                                         self.speed_column).fit(X, y)
        self.classes_ = self.pipeline_.classes_
        return self

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities, shape (n_samples, n_classes) in ``classes_`` order.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            Feature matrix, columns as in ``fit``.
        """
        check_is_fitted(self)
        return self.pipeline_.predict_proba(validate_data(self, X, reset=False))

    def predict(self, X) -> np.ndarray:
        """Most probable class, shape (n_samples,).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            Feature matrix, columns as in ``fit``.
        """
        check_is_fitted(self)
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


class SeverityRegressor(RegressorMixin, BaseEstimator):
    """The severity part of :class:`ClassifierDetector`: ``[one-hot damper, features]``
    -> remaining damping fraction, with one ridge regression per damper
    (:func:`make_regressor`).

    Parameters
    ----------
    n_groups : int
        Leading one-hot columns (4 dampers).
    speed_column : int or None
        Column of the speed in the input (one-hot columns included).
    alpha : float
        Ridge penalty.

    Attributes
    ----------
    pipeline_ : Pipeline
    n_features_in_ : int
    """

    def __init__(self, n_groups: int = 4, speed_column: int | None = -1,
                 alpha: float = 1.0) -> None:
        self.n_groups = n_groups
        self.speed_column = speed_column
        self.alpha = alpha

    def fit(self, X, y):
        """Fit the pipeline; returns ``self``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            One-hot failed damper (the first ``n_groups`` columns) followed by the features.
        y : array-like, shape (n_samples,)
            Remaining damping fraction of the failed damper (fraction of c_b).
        """
        X, y = validate_data(self, X, y, y_numeric=True)
        self.pipeline_ = make_regressor(self.speed_column, self.alpha, self.n_groups).fit(X, y)
        return self

    def predict(self, X) -> np.ndarray:
        """Estimated remaining fraction (not clipped), shape (n_samples,).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            One-hot failed damper (the first ``n_groups`` columns) followed by the features.
        """
        check_is_fitted(self)
        return self.pipeline_.predict(validate_data(self, X, reset=False))


def _codes(labels: Sequence[str]) -> np.ndarray:
    """Labels as indices into ``LABELS``: the estimators see integer classes (string
    classes that look like numbers trip scikit-learn 1.9's class-weight code)."""
    return np.asarray([LABELS.index(lab) for lab in labels], dtype=int)


def _shifted(speed_column: int | None) -> int | None:
    """The speed column once the one-hot failed damper is put in front."""
    return None if speed_column is None else speed_column + len(FAULT_LABELS)


def _one_hot(labels: Sequence[str]) -> np.ndarray:
    labels = np.asarray(labels, dtype=object)
    return (labels[:, None] == np.asarray(FAULT_LABELS, dtype=object)[None, :]).astype(float)


class RealisationSpeedSplit:
    """Cross-validation that holds out track realisations and speeds together.

    Realisations and speeds are each spread over ``n_splits`` folds with
    :class:`~sklearn.model_selection.GroupKFold`; fold k tests on the records
    whose realisation *and* speed fall in fold k and trains on those whose
    realisation and speed both fall elsewhere (records mixing the two are left
    out of that fold).

    Parameters
    ----------
    n_splits : int
        Number of folds (>= 2); needs at least that many distinct realisations
        and speeds.
    """

    def __init__(self, n_splits: int = 3) -> None:
        self.n_splits = n_splits

    def get_n_splits(self, X=None, y=None, groups=None) -> int:
        """Number of folds.

        Parameters
        ----------
        X, y, groups : object
            Ignored; present for scikit-learn compatibility.
        """
        return self.n_splits

    def split(self, X, y=None, groups=None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Train and test indices per fold.

        Parameters
        ----------
        X : array-like, shape (n_samples, ...)
        y : ignored
        groups : array-like, shape (n_samples, 2)
            Realisation (or track seed) and speed of each record.
        """
        if not (isinstance(self.n_splits, int) and self.n_splits >= 2):
            raise ParameterError(f"n_splits must be an integer >= 2, got {self.n_splits!r}")
        groups = np.asarray(groups)
        if groups.ndim != 2 or groups.shape[1] != 2 or len(groups) != len(X):
            raise ParameterError("groups must have shape (n_samples, 2): realisation and speed")
        folds = []
        for column, what in ((groups[:, 0], "track realisations"), (groups[:, 1], "speeds")):
            n_distinct = len(np.unique(column))
            if n_distinct < self.n_splits:
                raise ParameterError(f"cross-validation over {self.n_splits} folds needs at "
                                     f"least {self.n_splits} {what}; the data has {n_distinct}")
            fold = np.empty(len(column), dtype=int)
            for k, (_, test) in enumerate(GroupKFold(self.n_splits).split(column, groups=column)):
                fold[test] = k
            folds.append(fold)
        for k in range(self.n_splits):
            test = np.flatnonzero((folds[0] == k) & (folds[1] == k))
            train = np.flatnonzero((folds[0] != k) & (folds[1] != k))
            yield train, test


class ClassifierDetector(DamperDetector):
    """Failed damper from record features with a scikit-learn classifier, and its
    remaining damping from a regressor.

    Parameters
    ----------
    points : sequence of str or str
        Measured points the features use (default the four corners).
    groups : "auto" or sequence of str
        Feature groups, see :mod:`damperwatch.detectors.features`.
    model : {"logistic", "hgb", "forest"}
        Classifier family (see :func:`make_classifier`); logistic regression
        with speed interactions by default, chosen on held-out data
        (``docs/evaluation.md``).
    threshold : float
        Fault score ``1 - P(none)`` above which a damper is declared failed.
        0.8 by default: the classes are weighted equally in training, so the
        healthy class has a prior of 1/5 against 4/5 for "some damper failed";
        a threshold of 0.8 declares a failure when the record's likelihood
        ratio favours it, i.e. the decision at even prior odds of a healthy
        and a failed bogie.
    false_alarm_rate : float or None
        Target share of healthy records called failed.  When set (default
        0.01), :meth:`fit` scores every healthy training record with models
        that never saw its track (grouped cross-validation over the track
        realisations, ``n_splits=3``) and raises the decision threshold to the
        ``1 - false_alarm_rate / 2`` point of those out-of-fold fault scores
        (:func:`~damperwatch.detectors.point_margins.margin_rule`), never below
        ``threshold``.  A classifier trained on wide conditions is sure of
        itself on its own tracks and overconfident on new ones; the
        out-of-fold scores measure the latter.  None keeps ``threshold``.
    random_state : int or None
        Seed of the models.

    Attributes
    ----------
    threshold_ : float
        The fault score ``1 - P(none)`` above which a damper is declared
        failed: ``threshold``, or the calibrated value when
        ``false_alarm_rate`` is set.
    healthy_oof_scores_ : ndarray, shape (n_healthy,)
        Out-of-fold fault scores of the healthy training records the threshold
        was calibrated on (empty when ``false_alarm_rate`` is None).
    features_ : RecordFeatures
        The fitted feature step.
    points_ : tuple of str
        The points the detector reads.
    classifier_ : DamperClassifier
        Scaler and classifier on the feature matrix (classes are indices
        into ``LABELS``).
    regressor_ : SeverityRegressor
        One ridge regression per damper on the one-hot failed damper and the
        features: the remaining damping fraction of that damper.
    n_training_records_ : int
    speed_range_ : (float, float)
        Lowest and highest training speed [km/h]; records more than
        ``SPEED_MARGIN`` outside it draw a warning (the model extrapolates).
    classes_ : ndarray of str
        ``LABELS``: the column order of :meth:`class_scores` (the inner
        classifier's classes are indices into it).
    """

    name = "classifier"
    #: Types a saved model holds beyond skops' safe set (collected by persistence.py):
    #: the feature pipeline, the models and their scikit-learn internals.
    trusted_types: tuple[str, ...] = (
        "damperwatch.detectors.features.RecordFeatures",
        "damperwatch.detectors.classifiers.SpeedInteractions",
        "damperwatch.detectors.classifiers.DamperBlocks",
        "damperwatch.detectors.classifiers.DamperClassifier",
        "damperwatch.detectors.classifiers.SeverityRegressor",
        "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
        "sklearn.ensemble._hist_gradient_boosting.binning._BinMapper",
        "sklearn._loss.loss.HalfMultinomialLoss",
        "sklearn._loss.loss.AbsoluteError",
        "sklearn._loss.link.MultinomialLogit",
        "sklearn._loss.link.IdentityLink",
        "sklearn.tree._tree.Tree",
    )

    def __init__(self, points: Sequence[str] | str = CORNER_POINTS,
                 groups: str | Sequence[str] = "auto", model: str = "logistic",
                 threshold: float = 0.8, false_alarm_rate: float | None = 0.01,
                 random_state: int | None = 0) -> None:
        self.points = points
        self.groups = groups
        self.model = model
        self.threshold = threshold
        self.false_alarm_rate = false_alarm_rate
        self.random_state = random_state

    def fit(self, records: Iterable[Record], y=None) -> ClassifierDetector:
        """Learn the classifier and the severity regressor.

        Parameters
        ----------
        records : iterable of Record
            Training records, healthy and with one failed damper each; read one
            at a time (a lazy ``Dataset.records()`` keeps memory flat).
        y : optional
            Labels: a table ``{"failed": ..., "damping_11": ..., ...}`` (as
            ``Dataset.labels``), a sequence of such dicts, or a sequence of
            label strings (the remaining fractions then come from the records'
            metadata).  Default: each record's ``metadata["labels"]`` (or the
            simulator's metadata).

        Returns
        -------
        self

        Raises
        ------
        InputDataError
            Missing points, labels that are not one of ``LABELS`` (two failed
            dampers), or no healthy or no failed record.
        """
        from damperwatch.detectors.evaluation import label_rows, record_labels

        if not (isinstance(self.threshold, (int, float)) and 0.0 < self.threshold < 1.0):
            raise ParameterError(f"threshold must be in (0, 1), got {self.threshold!r}")
        rate = self.false_alarm_rate
        if rate is not None and not (isinstance(rate, (int, float)) and 0.0 < rate < 1.0):
            raise ParameterError(f"false_alarm_rate must be in (0, 1) or None, got {rate!r}")
        make_classifier(self.model)  # validates the name before any work
        features = RecordFeatures(points=self.points, groups=self.groups).fit()
        rows, found = [], []
        for rec, row in features.iter_transform(records):
            rows.append(row)
            found.append(record_labels(rec))
        X = np.vstack(rows)
        truth = label_rows(found, y)
        failed, remaining = truth["failed"], truth["remaining"]
        other = sorted(set(failed) - set(LABELS))
        if other:
            raise InputDataError(
                f"the classifier learns one failed damper at a time ({', '.join(LABELS)}); the "
                f"training labels also hold {', '.join(other)}: leave those records out"
            )
        if "none" not in failed or not np.any(failed != "none"):
            raise InputDataError("the classifier needs both healthy and failed records to learn "
                                 f"from; the training labels are only {sorted(set(failed))}")
        faulty = failed != "none"
        if np.any(~np.isfinite(remaining[faulty])):
            raise InputDataError("the severity regressor needs the remaining damping fraction "
                                 "of each failed damper; give labels with damping_jk columns")
        self.features_ = features
        self.points_ = features.points_
        self.classifier_ = DamperClassifier(self.model, features.speed_column_,
                                            self.random_state).fit(X, _codes(failed))
        X_fault = np.hstack([_one_hot(failed[faulty]), X[faulty]])
        self.regressor_ = SeverityRegressor(
            speed_column=_shifted(features.speed_column_)).fit(X_fault, remaining[faulty])
        self.classes_ = np.asarray(LABELS, dtype=object)
        self.healthy_oof_scores_ = np.zeros(0)
        self.threshold_ = float(self.threshold)
        if rate is not None:
            self.healthy_oof_scores_ = self._healthy_oof_scores(X, failed, truth)
            n, need = self.healthy_oof_scores_.size, math.ceil(1.0 / rate - 1e-9)
            if n < need:
                warnings.warn(
                    f"the decision threshold is set on {n} healthy record(s) scored out of "
                    f"fold, but a false-alarm rate of {rate:g} needs at least {need}: the "
                    "threshold is then about the largest of them; train on more healthy "
                    "records (more realisations)", UserWarning, stacklevel=2)
            self.threshold_ = max(self.threshold_, _threshold_above(
                margin_rule(self.healthy_oof_scores_, rate)))
        self.n_training_records_ = len(X)
        speeds = np.array([r.get("speed_kmh", np.nan) for r in found], dtype=float)
        self.speed_range_ = ((float(np.nanmin(speeds)), float(np.nanmax(speeds)))
                             if np.any(np.isfinite(speeds)) else (0.0, float("inf")))
        return self

    def _healthy_oof_scores(self, X: np.ndarray, failed: np.ndarray,
                            truth: dict[str, np.ndarray], n_splits: int = 3) -> np.ndarray:
        """Fault scores of the healthy rows of ``X`` from classifiers fitted without
        their track (grouped folds over the realisation, else the track seed)."""
        tracks = cv_groups(truth, n_splits)[:, 0]
        if len(np.unique(tracks)) < n_splits:
            raise InputDataError(
                f"calibrating the threshold to false_alarm_rate needs records of at least "
                f"{n_splits} tracks (realisations or seeds); these have "
                f"{len(np.unique(tracks))}: generate more realisations, or pass "
                "false_alarm_rate=None to keep the fixed threshold")
        codes = _codes(failed)
        healthy = failed == "none"
        out = np.full(len(X), np.nan)
        for train, test in GroupKFold(n_splits=n_splits).split(X, codes, tracks):
            test = test[healthy[test]]
            if not len(test) or len(np.unique(codes[train])) < 2:
                continue
            clf = DamperClassifier(self.model, self.features_.speed_column_,
                                   self.random_state).fit(X[train], codes[train])
            proba = clf.predict_proba(X[test])
            none = np.flatnonzero(clf.classes_ == 0)
            out[test] = 1.0 - (proba[:, none[0]] if len(none) else 0.0)
        return out[healthy & np.isfinite(out)]

    def _features(self, records: Iterable[Record]) -> np.ndarray:
        check_is_fitted(self)
        X = self.features_.transform(records)
        column = self.features_.speed_column_
        if column is not None:
            lo, hi = self.speed_range_
            outside = (X[:, column] < lo - SPEED_MARGIN) | (X[:, column] > hi + SPEED_MARGIN)
            if np.any(outside):
                warnings.warn(
                    f"{int(outside.sum())} record(s) at speeds outside the training range "
                    f"{lo:g}-{hi:g} km/h: the classifier extrapolates; train it on a dataset "
                    "that covers these speeds", UserWarning, stacklevel=3)
        return X

    def class_scores(self, records: Sequence[Record]) -> np.ndarray:
        """Class probabilities over ``LABELS``, shape (n_records, 5); rows sum to 1.

        Classes absent from the training data get probability 0.

        Parameters
        ----------
        records : sequence of Record
            Records to score, each with the points and speed the detector was fitted on
            (accelerations in m/s^2).
        """
        X = self._features(records)
        proba = self.classifier_.predict_proba(X)
        scores = np.zeros((len(X), len(LABELS)))
        scores[:, self.classifier_.classes_] = proba
        return scores

    def remaining_fraction(self, records: Sequence[Record], labels: Sequence[str]) -> np.ndarray:
        """Remaining damping fraction of the damper named per record, shape (n_records,).

        1.0 where the label is "none"; otherwise the regressor's estimate,
        clipped to [0, 1].

        Parameters
        ----------
        records : sequence of Record
            Records to score, each with the points and speed the detector was fitted on
            (accelerations in m/s^2).
        labels : sequence of str, length n_records
            Damper whose remaining damping is wanted, per record: one of ``LABELS``.
        """
        labels = np.asarray(labels, dtype=object)
        X = self._features(records)
        if len(labels) != len(X):
            raise InputDataError(f"{len(labels)} labels given for {len(X)} records")
        unknown = sorted(set(labels) - set(LABELS))
        if unknown:
            raise InputDataError(f"unknown damper label(s) {unknown}; use one of {list(LABELS)}")
        out = np.ones(len(X))
        fault = labels != "none"
        if np.any(fault):
            est = self.regressor_.predict(np.hstack([_one_hot(labels[fault]), X[fault]]))
            out[fault] = np.clip(est, 0.0, 1.0)
        return out


def _threshold_above(score: float) -> float:
    """The smallest threshold in (0, 1) that a fault score of ``score`` stays below
    (the decision is ``score >= threshold``)."""
    return float(min(np.nextafter(score, 2.0), np.nextafter(1.0, 0.0)))


def cv_groups(truth: dict[str, np.ndarray], n_splits: int,
              speed_bin: float = 10.0) -> np.ndarray:
    """Groups for :class:`RealisationSpeedSplit`, shape (n_records, 2).

    Column 0: the realisation index when it has at least ``n_splits`` distinct
    values, else the track seed (each record its own track).  Column 1: the
    speed, binned to ``speed_bin`` km/h when speeds are drawn from a range.

    Parameters
    ----------
    truth : dict of str to ndarray
        Ground truth from :func:`~damperwatch.detectors.evaluation.label_rows`; uses the
        ``"realisation"``, ``"seed"`` and ``"speed_kmh"`` arrays, each shape (n_records,).
    n_splits : int
        Number of cross-validation folds.
    speed_bin : float
        Width of the speed bins [km/h] used when speeds are drawn from a range.
    """
    realisation = truth["realisation"]
    if len(np.unique(realisation)) < n_splits:
        realisation = truth["seed"]
    speed = truth["speed_kmh"]
    if len(np.unique(speed)) > 3 * n_splits:
        speed = np.floor(speed / speed_bin) * speed_bin
    return np.column_stack([realisation, speed])


def cross_validate_models(records: Iterable[Record], y=None, models: Sequence[str] = MODELS,
                          n_splits: int = 3, points: Sequence[str] | str = CORNER_POINTS,
                          groups: str | Sequence[str] = "auto", threshold: float = 0.8,
                          random_state: int | None = 0) -> dict[str, dict]:
    """Grouped cross-validation of the classifier families on the same features.

    Each fold holds out track realisations and speeds together
    (:class:`RealisationSpeedSplit`, groups from :func:`cv_groups`); records
    with two failed dampers are left out.

    Parameters
    ----------
    records : iterable of Record
        Labelled records (read once, one at a time).
    y : optional
        Labels, as for :meth:`ClassifierDetector.fit`.
    models : sequence of str
        Families to compare (``MODELS``).
    n_splits : int
    points, groups, threshold, random_state
        As for :class:`ClassifierDetector`.

    Returns
    -------
    dict
        Per model: ``accuracy`` (right label, held-out records),
        ``isolation_accuracy`` (right damper, failed records),
        ``isolation_by_level`` (per remaining fraction, rounded to 0.1),
        ``false_alarm_rate`` (healthy records called failed), ``severity_mae``
        (given the true damper), ``n_test`` (held-out records over all folds),
        ``fit_seconds`` (classifier fits, all folds).
    """
    import time

    from damperwatch.detectors.evaluation import label_rows, record_labels

    for model in models:
        make_classifier(model)
    features = RecordFeatures(points=points, groups=groups).fit()
    rows, found = [], []
    for rec, row in features.iter_transform(records):
        rows.append(row)
        found.append(record_labels(rec))
    truth = label_rows(found, y)
    keep = np.isin(truth["failed"], LABELS)
    X = np.vstack(rows)[keep]
    truth = {k: v[keep] for k, v in truth.items()}
    failed, remaining = truth["failed"], truth["remaining"]
    splits = list(RealisationSpeedSplit(n_splits).split(X, groups=cv_groups(truth, n_splits)))
    decider = ClassifierDetector(threshold=threshold)
    level = np.round(remaining, 1)
    results = {}
    for model in models:
        pred, true, err, lev, seconds = [], [], [], [], 0.0
        for train, test in splits:
            if len(test) == 0 or len(set(failed[train])) < 2:
                continue
            start = time.perf_counter()
            clf = DamperClassifier(model, features.speed_column_, random_state).fit(
                X[train], _codes(failed[train]))
            seconds += time.perf_counter() - start
            proba = np.zeros((len(test), len(LABELS)))
            proba[:, clf.classes_] = clf.predict_proba(X[test])
            pred.append(decider._decide(proba))
            true.append(failed[test])
            lev.append(level[test])
            tr = train[failed[train] != "none"]
            te = test[failed[test] != "none"]
            reg = SeverityRegressor(speed_column=_shifted(features.speed_column_)).fit(
                np.hstack([_one_hot(failed[tr]), X[tr]]), remaining[tr])
            est = np.clip(reg.predict(np.hstack([_one_hot(failed[te]), X[te]])), 0, 1)
            err.append(np.abs(est - remaining[te]))
        if not pred:
            raise InputDataError("no cross-validation fold has both training and test records; "
                                 "use a dataset with more realisations and speeds")
        pred, true, lev = np.concatenate(pred), np.concatenate(true), np.concatenate(lev)
        healthy = true == "none"
        right = pred == true
        results[model] = {
            "accuracy": float(np.mean(right)),
            "isolation_accuracy": float(np.mean(right[~healthy])),
            "isolation_by_level": {f"{v:.1f}": float(np.mean(right[~healthy & (lev == v)]))
                                   for v in sorted(set(lev[~healthy].tolist()))},
            "false_alarm_rate": float(np.mean(pred[healthy] != "none")) if healthy.any()
            else None,
            "severity_mae": float(np.mean(np.concatenate(err))),
            "n_test": len(true),
            "fit_seconds": seconds,
        }
    return results
