"""The one place that touches filterpy: a plain predict/update loop.

filterpy's :class:`~filterpy.kalman.KalmanFilter` is the reference
implementation the fast steady-state path of :mod:`damperwatch.detectors.kalman`
is tested and benchmarked against.  filterpy 2.0.0 mis-shapes the innovation
when ``update(z, H=...)`` gets a 1-D ``z``; this adapter never passes ``H`` and
always hands ``z`` over as a column ``(dim_z, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FilterpyRun", "run_filterpy"]


@dataclass(frozen=True)
class FilterpyRun:
    """What the reference filter produced on one record.

    Attributes
    ----------
    innovations : ndarray, shape (n_samples, dim_z)
        ``y = z - H x_prior`` at each step.
    log_likelihood : ndarray, shape (n_samples,)
        ``log N(y; 0, S)`` of each step (filterpy's ``log_likelihood``).
    mahalanobis_sq : ndarray, shape (n_samples,)
        ``y' S^-1 y`` of each step.
    S : ndarray, shape (dim_z, dim_z)
        Innovation covariance at the last step.
    P_prior : ndarray, shape (dim_x, dim_x)
        Prior state covariance at the last step.
    """

    innovations: np.ndarray
    log_likelihood: np.ndarray
    mahalanobis_sq: np.ndarray
    S: np.ndarray
    P_prior: np.ndarray


def run_filterpy(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 measurements: np.ndarray, x0: np.ndarray | None = None,
                 P0: np.ndarray | None = None) -> FilterpyRun:
    """Run filterpy's Kalman filter (predict, then update) over a record.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        State transition.
    H : ndarray, shape (m, n)
        Measurement matrix.
    Q : ndarray, shape (n, n)
        Process noise covariance per step.
    R : ndarray, shape (m, m)
        Measurement noise covariance.
    measurements : ndarray, shape (n_samples, m)
        Time first here, as filterpy consumes it.
    x0 : ndarray, shape (n,), optional
        Posterior state before the first step (zeros).
    P0 : ndarray, shape (n, n), optional
        Posterior covariance before the first step (``Q``).

    Returns
    -------
    FilterpyRun
    """
    from filterpy.kalman import KalmanFilter

    n, m = F.shape[0], H.shape[0]
    kf = KalmanFilter(dim_x=n, dim_z=m)
    kf.F, kf.H, kf.Q, kf.R = F.copy(), H.copy(), Q.copy(), R.copy()
    kf.x = np.zeros((n, 1)) if x0 is None else np.asarray(x0, dtype=float).reshape(n, 1)
    kf.P = Q.copy() if P0 is None else np.array(P0, dtype=float)
    z = np.asarray(measurements, dtype=float)
    n_samples = z.shape[0]
    innovations = np.empty((n_samples, m))
    loglik = np.empty(n_samples)
    maha = np.empty(n_samples)
    P_prior = kf.P
    for k in range(n_samples):
        kf.predict()
        P_prior = kf.P.copy()
        kf.update(z[k].reshape(m, 1))
        innovations[k] = kf.y[:, 0]
        loglik[k] = kf.log_likelihood
        maha[k] = float(kf.y[:, 0] @ kf.SI @ kf.y[:, 0])
    return FilterpyRun(innovations, loglik, maha, kf.S.copy(), P_prior)
