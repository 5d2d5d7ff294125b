"""Gaussian-level energy balance of each species (eq:T1T2 of Barrat and Trizac 2002).

With Gaussian velocity distributions at temperatures T_i, the collisional
rate of change of T_i is dT_i/dt|_coll = -L_i(T) with

    L_i = m_i K_d sum_j chi_ij sigma_ij^(d-1) n_j mu_ji
          [ mu_ji (1 - alpha_ij^2) g_ij^2 + 4 (1 + alpha_ij) (T_i - T_j)/(m_i + m_j) ] g_ij,

    g_ij^2 = 2 T_i/m_i + 2 T_j/m_j,   mu_ji = m_j/(m_i + m_j),
    K_d = pi^((d-1)/2) / (d Gamma(d/2)).

The sum runs over all species j, the i-i term included: with j = i it is the
paper's 2 (1 - alpha_ii^2) n_i chi_ii sigma_ii^(d-1) T_i^(3/2)/m_i^(3/2).  The
steady state of eq:T1T2 is FT_i = L_i for every species.  L_i is
homogeneous of degree 3/2 in the temperatures.

Units: T [energy], m [mass], n [length^-d], sigma [length]; L_i [energy/time].
"""

from __future__ import annotations

import math

import numpy as np

from granmix._labels import renamed_keywords
from granmix.errors import ParameterError
from granmix.mixture import real_array

__all__ = ["log_pair_weights", "balance_constant", "pair_weight", "partner_density",
           "energy_loss", "loss_coefficients", "binary_loss", "collisional_loss",
           "cooling_rates", "collision_frequency"]


def balance_constant(dim: int) -> float:
    """K_d = pi^((d-1)/2) / (d Gamma(d/2)), the prefactor of eq:T1T2."""
    # through logarithms: Gamma(d/2) overflows a float beyond d = 342
    return math.exp(0.5 * (dim - 1) * math.log(math.pi) - math.log(dim) - math.lgamma(dim / 2))


def pair_weight(mixture, number_density=None) -> np.ndarray:
    """w_ij = K_d chi_ij sigma_ij^(d-1) n_j, shape (..., N, N) [length^(d-1) / length^d]."""
    n = (mixture.number_density if number_density is None
         else np.asarray(number_density, dtype=float))
    return (balance_constant(mixture.dim) * mixture.pair_correlation
            * mixture.pair_diameter ** (mixture.dim - 1) * n[..., None, :])


def loss_coefficients(mass, weight, restitution):
    """Split L_i = sum_j [A_ij g_ij^2 + B_ij (T_i - T_j)] g_ij into its
    temperature-independent coefficients

        A_ij = m_i w_ij mu_ji^2 (1 - alpha_ij^2),
        B_ij = 4 m_i w_ij mu_ji (1 + alpha_ij) / (m_i + m_j),

    with w_ij = K_d chi_ij sigma_ij^(d-1) n_j; shapes (..., N, N)."""
    mi, mj = mass[..., :, None], mass[..., None, :]
    mu_ji = mj / (mi + mj)
    a = mi * weight * mu_ji**2 * (1.0 - restitution**2)
    b = 4.0 * mi * weight * mu_ji * (1.0 + restitution) / (mi + mj)
    return a, b


def energy_loss(mass, temperatures, weight, restitution) -> np.ndarray:
    """L_i from plain arrays: masses (..., N), temperatures (..., N),
    pair weights w_ij = K_d chi_ij sigma_ij^(d-1) n_j (..., N, N) and
    restitution (..., N, N).  See the module docstring."""
    T = temperatures
    a, b = loss_coefficients(mass, weight, restitution)
    g2 = 2.0 * T[..., :, None] / mass[..., :, None] + 2.0 * T[..., None, :] / mass[..., None, :]
    return np.sum((a * g2 + b * (T[..., :, None] - T[..., None, :])) * np.sqrt(g2), axis=-1)


def binary_loss(gamma, a11, a12, a21, a22, b12, b21, inv_m1, inv_m2):
    """(L_1, L_2) of two species at T1 = gamma, T2 = 1, from the coefficients of
    :func:`loss_coefficients` given as flat arrays (elementwise in every
    argument, for vectorised root finders)."""
    g11 = 4.0 * gamma * inv_m1
    g12 = 2.0 * gamma * inv_m1 + 2.0 * inv_m2
    g22 = 4.0 * inv_m2
    s12 = np.sqrt(g12)
    cross = gamma - 1.0
    loss1 = a11 * g11 * np.sqrt(g11) + (a12 * g12 + b12 * cross) * s12
    loss2 = a22 * g22 * np.sqrt(g22) + (a21 * g12 - b21 * cross) * s12
    return loss1, loss2


def temperature_array(mixture, temperatures) -> np.ndarray:
    """``temperatures`` as floats of shape (..., N) (:func:`granmix.mixture.real_array`),
    or :class:`ParameterError`: a negative temperature or a wrong number of species is
    refused by name; NaN gives NaN, as for a solver's trial values."""
    T = real_array("temperatures", temperatures)
    n = mixture.n_species
    if T.ndim == 0 or T.shape[-1] != n:
        raise ParameterError("temperatures", f"give {n} values (one per species), got "
                                             f"shape {T.shape}")
    if np.any(T < 0):
        raise ParameterError("temperatures", "must be >= 0")
    return T


def partner_density(mixture, number_density) -> np.ndarray:
    """The collision partners' number densities: the mixture's (None), or
    ``number_density`` read by :func:`granmix.mixture.real_array`, one finite
    value >= 0 per species (broadcast with the mixture's), or :class:`ParameterError`."""
    if number_density is None:
        return mixture.number_density
    n = real_array("number_density", number_density)
    if n.ndim == 0 or n.shape[-1] != mixture.n_species:
        raise ParameterError("number_density", f"give {mixture.n_species} values (one per "
                                               f"species), got shape {n.shape}")
    try:
        np.broadcast_shapes(n.shape, mixture.number_density.shape)
    except ValueError:
        raise ParameterError("number_density", f"shape {n.shape} does not broadcast with the "
                                               f"mixture's batch, shape "
                                               f"{mixture.number_density.shape}") from None
    if not np.all(np.isfinite(n)) or np.any(n < 0):
        raise ParameterError("number_density", "must be finite and >= 0")
    return n


@renamed_keywords(density="number_density")
def collisional_loss(mixture, temperatures, *, number_density=None) -> np.ndarray:
    """L_i(T): minus the collisional rate of change of T_i, shape (..., N) [energy/time].

    ``number_density`` overrides the number densities of the collision partners
    (used for the tracer limit, where the tracer's own density is zero).  Beyond
    the floating-point range (temperatures near 1e308) the losses are +-inf or
    NaN, without a warning.
    """
    T = temperature_array(mixture, temperatures)
    weight = pair_weight(mixture, partner_density(mixture, number_density))
    with np.errstate(over="ignore", invalid="ignore"):
        return energy_loss(mixture.mass, T, weight, mixture.restitution)


@renamed_keywords(density="number_density")
def cooling_rates(mixture, temperatures, *, number_density=None) -> np.ndarray:
    """zeta_i = L_i / T_i [1/time], the collisional cooling rate of each species."""
    T = temperature_array(mixture, temperatures)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        # beyond the float range (T_i subnormal next to a hot partner): +-inf, no warning
        return collisional_loss(mixture, T, number_density=number_density) / T


def collision_frequency(mixture, temperatures) -> np.ndarray:
    """nu_i [1/time]: collisions per unit time of one particle of species i (Gaussian level).

    ``nu_i = sum_j chi_ij sigma_ij^(d-1) n_j beta_1 <|g_ij|>``, with
    beta_1 = pi^((d-1)/2)/Gamma((d+1)/2) the hemisphere integral of sigma.ghat and
    ``<|g_ij|> = sqrt(2T_i/m_i + 2T_j/m_j) Gamma((d+1)/2)/Gamma(d/2)`` the mean
    relative speed, so nu_i = sum_j chi_ij sigma_ij^(d-1) n_j pi^((d-1)/2)/Gamma(d/2) g_ij.
    """
    T = temperature_array(mixture, temperatures)
    m = mixture.mass
    g2 = 2.0 * T[..., :, None] / m[..., :, None] + 2.0 * T[..., None, :] / m[..., None, :]
    # pair_weight carries K_d = pi^((d-1)/2)/(d Gamma(d/2)); the frequency needs d K_d
    return mixture.dim * np.sum(pair_weight(mixture) * np.sqrt(g2), axis=-1)


def log_pair_weights(mixture, heating, size):
    """ln of the pair weights w_ij = K_d chi_ij sigma_ij^(d-1) n_j (partner densities),
    (size, N, N): through logarithms, so that no power of sigma, no Gamma(d/2) and no
    density overflows (-inf for an absent partner)."""
    n = mixture.n_species
    dim = mixture.dim
    log_kd = 0.5 * (dim - 1) * math.log(math.pi) - math.log(dim) - math.lgamma(dim / 2)
    shape = mixture.batch_shape + (n, n)
    with np.errstate(divide="ignore"):
        log_w = np.log(mixture.pair_diameter)
        if log_w.shape == shape:  # in place (the same operations, no batch-sized temporaries)
            log_w *= dim - 1
            log_w += log_kd + np.log(mixture.pair_correlation)
            log_w += np.log(heating.partner_density(mixture))[..., None, :]
        else:
            log_w = (log_kd + np.log(mixture.pair_correlation) + (dim - 1) * log_w
                     + np.log(heating.partner_density(mixture))[..., None, :])
    return np.broadcast_to(log_w, shape).reshape(size, n, n)
