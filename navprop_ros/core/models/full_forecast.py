# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The full model's forecast at held kinematics: the future as a linear map of now.

With the kinematics held, one step of :class:`~navprop_ros.core.models.full_model.FullModel`
is affine in its state (``S <- Phi S + Gamma`` for the random-constant
columns, ``P <- Phi P Phi^T`` for the fix part, ``P_j <- Phi_j P_j Phi_j^T +
Q_j`` for each noise term), so the state at every forecast horizon is a
fixed map of the state now: ``S_h = Phi_h S + Gamma_h``. A
:class:`ForecastPlan` holds those maps, restricted to the rows a forecast
reads (east-north position), built once per kinematics and horizon set from
the same step
transitions :meth:`~navprop_ros.core.models.full_model.FullModel.propagate` uses.
Each forecast is then a few matrix products and dot products of rows. It is the stepped
forecast (copy, propagate, read) reassociated: equal to rounding.
"""

from dataclasses import dataclass
import functools
from typing import Callable, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ['ForecastPlan', 'PlannedModel']

#: one step's ``(Phi (9, 9), Gamma (9, 24), Phi_j (m, 12, 12), Q_j (m, 12, 12))`` for dt (s)
StepFunction = Callable[[float], tuple[NDArray[np.float64], ...]]

#: most equal steps composed at once (bounds the memory of a long look-ahead)
_CHUNK = 256


class PlannedModel(Protocol):
    """The state a plan maps (that of :class:`~navprop_ros.core.models.full_model.FullModel`)."""

    sens: NDArray[np.float64]
    sigma: NDArray[np.float64]
    cov_fix: NDArray[np.float64]
    noise_cov: NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class ForecastPlan:
    """The maps from the state now to the state at each horizon, kinematics held.

    Attributes
    ----------
    nav : ndarray, shape (2 * H, 9)
        The east-north position rows of ``Phi_h`` (m per unit state), applied
        to the navigation state now: the east rows of every horizon, then the
        north rows (so that a product with the state gives each component's
        horizons contiguous).
    inputs : ndarray, shape (2 * H, 24)
        The same rows of ``Gamma_h``, laid out as :attr:`nav`: the east-north
        position response to each unit random constant over the horizon, m.
    noise_nav : ndarray, shape (m, 2 * H, 12)
        The same rows of each noise term's ``Phi_j,h``, laid out as :attr:`nav`.
    noise_added : ndarray, shape (H, 2, 2)
        East-north block of the noise covariance added over the horizon,
        summed over the terms, m^2.
    """

    nav: NDArray[np.float64]
    inputs: NDArray[np.float64]
    noise_nav: NDArray[np.float64]
    noise_added: NDArray[np.float64]

    @classmethod
    def build(cls, step: StepFunction, horizons_s: tuple[float, ...]) -> 'ForecastPlan':
        """Compose the step transitions up to each horizon.

        The horizons are split into runs of equal steps (:func:`_runs`); within
        a run the ``k``-step maps come from the powers of one step
        (:func:`_powers`; of each noise term only the position rows,
        :func:`_row_powers`, and the run's end by doubling), a few stacked
        products, not one per horizon, and each run starts from the maps at
        the end of the one before.

        Parameters
        ----------
        step : callable
            ``step(dt_s)`` returns the transitions of one step of ``dt_s``
            seconds with the kinematics held (cached by the model).
        horizons_s : tuple of float
            Times ahead, s, rising.
        """
        phi, gamma, phi_j, q_j = step(float(horizons_s[0]))
        total: _Total | None = None   # the start: identity maps, nothing added
        steps: dict[float, tuple[NDArray[np.float64], ...]] = {}
        parts = []
        for dt_s, count in _runs(horizons_s):
            for chunk in range(0, count, _CHUNK):
                size = min(_CHUNK, count - chunk)
                if dt_s > 0.0:
                    one = steps.get(dt_s) or _multiple(steps, dt_s) or step(dt_s)
                    steps[dt_s] = one
                    run, total = _run(one, size, total)
                else:
                    total = total or _Total(
                        phi=np.eye(phi.shape[0]), gamma=np.zeros(gamma.shape),
                        phi_j=np.broadcast_to(np.eye(phi_j.shape[-1]), phi_j.shape).copy(),
                        q_j=np.zeros(q_j.shape))
                    run = _repeat(total, size)
                parts.append(run)
        phi_h, gamma_h, noise_rows, noise_added = (np.concatenate(arrs, axis=axis) for arrs, axis
                                                   in zip(zip(*parts), (0, 0, 1, 0)))
        plan = cls(nav=_by_component(phi_h), inputs=_by_component(gamma_h),
                   noise_nav=_by_component(noise_rows),
                   noise_added=np.ascontiguousarray(noise_added))
        for arr in (plan.nav, plan.inputs, plan.noise_nav, plan.noise_added):
            arr.setflags(write=False)
        return plan

    def covariances(self, model: PlannedModel) -> NDArray[np.float64]:
        """Return the east-north covariance (H, 2, 2) of ``model``'s state at each horizon, m^2.

        Each part is the rows ``A_h`` of a map times a covariance times
        ``A_h^T``: of the random constants ``(pos sigma)(pos sigma)^T`` (``pos
        = Phi_h S + Gamma_h``, the position rows only, the constants of zero
        sigma left out), of the fix part ``(Phi_h P_fix) Phi_h^T`` (skipped
        while ``P_fix`` is zero, which adds exactly nothing) and of each
        noise term ``(Phi_j,h P_j) Phi_j,h^T``. One product per part gives the
        left factors of all horizons; the 2 x 2 outputs are then dot products
        of rows (:func:`_row_dots`), the rows being laid out by component.

        Parameters
        ----------
        model : PlannedModel
            The model now (read, not changed).
        """
        active, inputs = self._scaled_inputs(model.sigma)
        scaled = self.nav @ (model.sens[:, active] * model.sigma[active])
        scaled += inputs
        diag, cross = _row_dots(scaled, scaled)
        if model.cov_fix.any():
            more = _row_dots(self.nav @ model.cov_fix, self.nav)
            diag += more[0]
            cross += more[1]
        if self.noise_nav.shape[0]:
            more = _row_dots(self.noise_nav @ model.noise_cov, self.noise_nav)
            diag += more[0].sum(axis=0)
            cross += more[1].sum(axis=0)
        n_h = cross.shape[-1]
        cov = np.empty((n_h, 2, 2))
        cov[:, 0, 0], cov[:, 1, 1] = diag[:n_h], diag[n_h:]
        cov[:, 0, 1] = cov[:, 1, 0] = cross
        if self.noise_nav.shape[0]:
            cov += self.noise_added
        return cov

    def _scaled_inputs(self, sigma: NDArray[np.float64]
                       ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        """Return the columns of nonzero ``sigma`` and :attr:`inputs`' of them times sigma.

        Cached per ``sigma`` (the model's, fixed once it is built).
        """
        key = sigma.tobytes()
        found = self._by_sigma.get(key)
        if found is None:
            active = np.flatnonzero(sigma)
            found = (active, np.ascontiguousarray(self.inputs[:, active] * sigma[active]))
            self._by_sigma.clear()  # one model per plan: keep the last only
            self._by_sigma[key] = found
        return found

    @functools.cached_property
    def _by_sigma(self) -> dict[bytes, tuple[NDArray[np.intp], NDArray[np.float64]]]:
        """Return the cache of :meth:`_scaled_inputs` (empty at first)."""
        return {}


def _row_dots(left: NDArray[np.float64], right: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the dot products of the rows that make ``left_h right_h^T`` per horizon.

    ``left`` and ``right`` are (..., 2 * H, d) with the rows laid out by
    component, as :attr:`ForecastPlan.nav`; ``left_h right_h^T`` must be
    symmetric (``left = right M``, ``M`` symmetric). Returns the diagonal
    (..., 2 * H): east-east of each horizon, then north-north; and the
    east-north product (..., H).
    """
    n_h = left.shape[-2] // 2
    diag = np.vecdot(left, right)
    cross = np.vecdot(left[..., :n_h, :], right[..., n_h:, :])
    return diag, cross


def _by_component(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return rows (..., H, 2, d) laid out east rows first: (..., 2 * H, d), contiguous."""
    *lead, n_h, _, d = rows.shape
    out = np.ascontiguousarray(np.swapaxes(rows, -2, -3)).reshape(*lead, 2 * n_h, d)
    return out


def _by_horizon(rows: NDArray[np.float64], n_h: int) -> NDArray[np.float64]:
    """Return rows (m, H * 2, d) laid out by horizon, the terms side by side: (H, 2, m * d)."""
    m, d = rows.shape[0], rows.shape[-1]
    out: NDArray[np.float64] = rows.reshape(m, n_h, 2, d).transpose(1, 2, 0, 3).reshape(
        n_h, 2, m * d)
    return out


@dataclass(frozen=True, kw_only=True)
class _Total:
    """The maps from the state now to the end of the runs so far (full matrices).

    ``phi`` (9, 9) and ``gamma`` (9, 24) of the navigation state and its
    random-constant columns; ``phi_j`` and ``q_j`` (m, 12, 12) of each noise
    term.
    """

    phi: NDArray[np.float64]
    gamma: NDArray[np.float64]
    phi_j: NDArray[np.float64]
    q_j: NDArray[np.float64]


#: one run's per-horizon maps, east-north position rows: ``(Phi_h (k, 2, 9), Gamma_h (k, 2,
#: 24), Phi_j,h (m, k, 2, 12), noise covariance added (k, 2, 2))``
RunMaps = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                NDArray[np.float64]]


@functools.lru_cache(maxsize=8)
def _runs(horizons_s: tuple[float, ...]) -> tuple[tuple[float, int], ...]:
    """Split the horizons into runs of equal steps: ``[(dt_s, count), ...]``."""
    runs: list[tuple[float, int]] = []
    previous = 0.0
    for horizon in horizons_s:
        dt = max(float(horizon) - previous, 0.0)
        previous = max(previous, float(horizon))
        if runs and runs[-1][0] == dt:
            runs[-1] = (dt, runs[-1][1] + 1)
        else:
            runs.append((dt, 1))
    return tuple(runs)


def _multiple(steps: dict[float, tuple[NDArray[np.float64], ...]], dt_s: float
              ) -> tuple[NDArray[np.float64], ...] | None:
    """Return the step of ``dt_s`` composed of ``n`` known shorter ones, if it is a multiple.

    ``dt_s = n h`` exactly for a known step ``h`` (``n <= 64``): ``Phi^n``,
    ``sum_(i<n) Phi^i Gamma`` and, per noise term, by doubling
    (:func:`_power_and_sum`); the same step to rounding as discretising
    ``dt_s`` anew, at a fraction of the cost. None if there is no such step.
    """
    for h, (phi, gamma, phi_j, q_j) in steps.items():
        n = round(dt_s / h)
        if 2 <= n <= 64 and n * h == dt_s:
            p = _powers(phi[None], n)[0]
            end, q_sum = _power_and_sum(np.asarray(phi_j), np.asarray(q_j), n)
            return p[n], p[:n].sum(axis=0) @ gamma, end, q_sum
    return None


def _powers(phi: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """Return ``phi^0 .. phi^count`` of each of (m, d, d): (m, count + 1, d, d).

    By doubling: with ``phi^0 .. phi^(k-1)`` known, ``phi^(k+i) = phi^i
    phi^k`` for all ``i`` at once is one product of the stacked rows.
    """
    m, d = phi.shape[0], phi.shape[-1]
    out = np.empty((m, count + 1, d, d))
    out[:, 0] = np.eye(d)
    known, power = 1, phi
    while known <= count:
        j = min(known, count + 1 - known)
        out[:, known:known + j] = (out[:, :j].reshape(m, j * d, d) @ power).reshape(m, j, d, d)
        known += j
        if known <= count:
            power = power @ power
    return out


def _row_powers(phi: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """Return the east-north position rows of ``phi^0 .. phi^count``: (m, count + 1, 2, d).

    By doubling, as :func:`_powers`, but carrying only the two rows a
    forecast reads: ``rows(phi^(k+i)) = rows(phi^i) phi^k``.
    """
    m, d = phi.shape[0], phi.shape[-1]
    out = np.empty((m, count + 1, 2, d))
    out[:, 0] = np.eye(d)[:2]
    known, power = 1, phi
    while known <= count:
        j = min(known, count + 1 - known)
        out[:, known:known + j] = (out[:, :j].reshape(m, j * 2, d) @ power).reshape(m, j, 2, d)
        known += j
        if known <= count:
            power = power @ power
    return out


def _power_and_sum(phi: NDArray[np.float64], q: NDArray[np.float64], count: int
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``phi^count`` and ``sum_(i<count) phi^i q phi^i^T`` of each of (m, d, d).

    By binary doubling: ``count`` steps of ``(phi, q)`` compose as
    ``(Phi_b Phi_a, Phi_b Q_a Phi_b^T + Q_b)``, a few stacked products.
    """
    acc: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    base = (phi, q)
    while count:
        if count & 1:
            acc = base if acc is None else _compose(acc, base)
        count >>= 1
        if count:
            base = _compose(base, base)
    assert acc is not None  # count >= 1
    return acc


def _compose(first: tuple[NDArray[np.float64], NDArray[np.float64]],
             then: tuple[NDArray[np.float64], NDArray[np.float64]]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the transition and added covariance of ``first`` followed by ``then``."""
    (phi_a, q_a), (phi_b, q_b) = first, then
    q = phi_b @ q_a @ np.swapaxes(phi_b, -1, -2) + q_b
    return phi_b @ phi_a, 0.5 * (q + np.swapaxes(q, -1, -2))


def _run(one: tuple[NDArray[np.float64], ...], count: int,
         total: _Total | None) -> tuple[RunMaps, _Total]:
    """Return the maps after 1..count equal steps following ``total``, and the new total.

    With ``P_k`` the ``k``-th power of the step: ``Phi = P_k T_phi``, ``Gamma
    = P_k T_gamma + sum_(i<k) P_i gamma`` and, per noise term, ``Q = P_k T_q
    P_k^T + sum_(i<k) P_i q P_i^T``; per horizon only the position rows are
    composed (of the noise terms' ``P_k`` too), the run's end in full (by
    doubling for the noise terms). ``total`` None is the start (identity
    maps, nothing added): its products are skipped, the result is the same.
    """
    phi, gamma, phi_j, q_j = one
    d, m, dj = phi.shape[0], phi_j.shape[0], phi_j.shape[-1]
    p = _powers(phi[None], count)[0]
    rows_p = p[1:, :2].reshape(count * 2, d)
    steps = np.cumsum((p[:count, :2].reshape(count * 2, d) @ gamma).reshape(count, 2, -1),
                      axis=0)
    steps_end = p[:count].sum(axis=0) @ gamma
    q_j = np.asarray(q_j)
    rows_all = _row_powers(np.asarray(phi_j), count)
    rows = rows_all[:, 1:].reshape(m, 2 * count, dj)
    before = rows_all[:, :count].reshape(m, 2 * count, dj)
    added = np.cumsum(_term_sum(before @ q_j, before, count), axis=0)
    end, q_sum = _power_and_sum(np.asarray(phi_j), q_j, count)
    if total is None:
        new = _Total(phi=p[count], gamma=steps_end, phi_j=end, q_j=q_sum)
        return (rows_p.reshape(count, 2, d), steps, rows.reshape(m, count, 2, dj), added), new
    ahead = (rows_p @ total.phi).reshape(count, 2, d)
    gamma_h = (rows_p @ total.gamma).reshape(count, 2, -1) + steps
    noise_rows = (rows @ total.phi_j).reshape(m, count, 2, dj)
    q_total = end @ total.q_j @ np.swapaxes(end, -1, -2) + q_sum
    new = _Total(phi=p[count] @ total.phi, gamma=p[count] @ total.gamma + steps_end,
                 phi_j=end @ total.phi_j, q_j=0.5 * (q_total + np.swapaxes(q_total, -1, -2)))
    maps = (ahead, gamma_h, noise_rows, _term_sum(rows @ total.q_j, rows, count) + added)
    return maps, new


def _term_sum(a: NDArray[np.float64], b: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """Return ``sum_j a_j b_j^T`` per horizon of rows (m, count * 2, d): (count, 2, 2).

    The terms side by side (:func:`_by_horizon`), so one batched product does
    the sum over them.
    """
    out: NDArray[np.float64] = _by_horizon(a, count) @ _by_horizon(b, count).mT
    return out


def _repeat(total: _Total, count: int) -> RunMaps:
    """Return the maps of ``count`` horizons that add no time: the total each."""
    rows = total.phi_j[:, :2]
    block = _term_sum(rows @ total.q_j, rows, 1)[0]
    return (np.repeat(total.phi[None, :2], count, 0), np.repeat(total.gamma[None, :2], count, 0),
            np.repeat(rows[:, None], count, 1), np.repeat(block[None], count, 0))
